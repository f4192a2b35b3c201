// The OpenAPI document, written by hand next to the router so both change together (see the router test).
#include "server/openapi.h"

namespace unveil::server {

using nlohmann::json;

namespace {

json ref(const char* name) { return json{{"$ref", std::string("#/components/schemas/") + name}}; }

json jsonContent(const json& schema) { return json{{"application/json", {{"schema", schema}}}}; }

json errorResponse(const char* description) {
  return json{{"description", description}, {"content", jsonContent(ref("Error"))}};
}

json jsonOk(const char* description, const json& schema) {
  return json{{"description", description}, {"content", jsonContent(schema)}};
}

json idParameter() {
  return json::array({json{{"name", "id"},
                           {"in", "path"},
                           {"required", true},
                           {"schema", {{"type", "string"}, {"pattern", "^[A-Za-z0-9_-][A-Za-z0-9._-]{0,63}$"}}}}});
}

json vec3Schema() {
  return json{{"type", "array"}, {"items", {{"type", "number"}}}, {"minItems", 3}, {"maxItems", 3}};
}

json build() {
  json schemas;
  schemas["Error"] = {
      {"type", "object"},
      {"required", {"error"}},
      {"properties",
       {{"error",
         {{"type", "object"},
          {"required", {"code", "message", "field"}},
          {"properties",
           {{"code", {{"type", "string"}}},
            {"message", {{"type", "string"}}},
            {"field", {{"type", {"string", "null"}}, {"nullable", true}}}}}}}}}};
  schemas["ViewDescription"] = {
      {"type", "object"},
      {"description", "PROTOCOL.md section 3; unknown keys are rejected."},
      {"required", {"camera"}},
      {"properties",
       {{"width", {{"type", "integer"}, {"minimum", 16}, {"maximum", 7680}}},
        {"height", {{"type", "integer"}, {"minimum", 16}, {"maximum", 4320}}},
        {"camera", {{"type", "object"}}},
        {"transferFunction", {{"type", "object"}}},
        {"shading", {{"type", "object"}}},
        {"stepVoxels", {{"type", "number"}}},
        {"background", vec3Schema()},
        {"lens", {{"type", "object"}}}}}};
  schemas["RenderRequest"] = {
      {"allOf",
       {ref("ViewDescription"),
        {{"type", "object"},
         {"required", {"volume"}},
         {"properties",
          {{"volume", {{"type", "string"}}},
           {"format", {{"type", "string"}, {"enum", {"jpeg", "png"}}}},
           {"quality", {{"type", "integer"}, {"minimum", 1}, {"maximum", 100}}}}}}}}};
  schemas["PickRequest"] = {
      {"allOf",
       {ref("ViewDescription"),
        {{"type", "object"},
         {"required", {"volume", "px"}},
         {"properties",
          {{"volume", {{"type", "string"}}},
           {"px", {{"type", "array"}, {"items", {{"type", "number"}}}, {"minItems", 2}, {"maxItems", 2}}}}}}}}};
  schemas["PickResult"] = {{"type", "object"},
                           {"required", {"hit"}},
                           {"properties", {{"hit", {{"type", "boolean"}}}, {"point", vec3Schema()}, {"lens", {{"type", "object"}}}}}};
  schemas["VolumeSummary"] = {{"type", "object"},
                              {"properties",
                               {{"id", {{"type", "string"}}},
                                {"name", {{"type", "string"}}},
                                {"dims", vec3Schema()},
                                {"dtype", {{"type", "string"}}},
                                {"memoryBytes", {{"type", "integer"}}},
                                {"format", {{"type", "string"}}},
                                {"file", {{"type", "string"}}}}}};
  schemas["VolumeDetails"] = {
      {"type", "object"},
      {"properties",
       {{"id", {{"type", "string"}}},
        {"name", {{"type", "string"}}},
        {"dims", vec3Schema()},
        {"spacingMm", vec3Schema()},
        {"extentMm", vec3Schema()},
        {"dtype", {{"type", "string"}, {"enum", {"uint8", "uint16", "float32"}}}},
        {"valueRange", {{"type", "array"}, {"items", {{"type", "number"}}}}},
        {"histogram",
         {{"type", "object"},
          {"properties",
           {{"bins", {{"type", "integer"}}},
            {"range", {{"type", "array"}}},
            {"counts", {{"type", "array"}, {"items", {{"type", "integer"}}}}}}}}},
        {"memoryBytes", {{"type", "integer"}}},
        {"residentBytes", {{"type", "integer"}}},
        {"provenance",
         {{"type", "object"},
          {"properties",
           {{"format", {{"type", "string"}}},
            {"source", {{"type", "string"}}},
            {"originalType", {{"type", "string"}}},
            {"file", {{"type", "string"}}},
            {"dims", vec3Schema()},
            {"spacingMm", vec3Schema()}}}}}}}};
  schemas["VolumeLoadRequest"] = {{"type", "object"},
                                  {"required", {"path"}},
                                  {"properties", {{"path", {{"type", "string"}}}, {"id", {{"type", "string"}}}}}};
  schemas["Health"] = {{"type", "object"},
                       {"properties",
                        {{"status", {{"type", "string"}}},
                         {"version", {{"type", "string"}}},
                         {"backend", {{"type", "string"}}},
                         {"volumes", {{"type", "integer"}}},
                         {"sessions", {{"type", "integer"}}},
                         {"jpegEncoder", {{"type", "string"}}},
                         {"devices",
                          {{"type", "array"},
                           {"items",
                            {{"type", "object"},
                             {"properties",
                              {{"name", {{"type", "string"}}},
                               {"workers", {{"type", "integer"}}},
                               {"sessions", {{"type", "integer"}}},
                               {"volumes", {{"type", "integer"}}},
                               {"residentBytes", {{"type", "integer"}}},
                               {"freeBytes", {{"type", "integer"}}}}}}}}}}}};

  json paths;
  paths["/api/v1/health"]["get"] = {{"summary", "Server status"},
                                     {"responses", {{"200", jsonOk("Status", ref("Health"))}}}};
  paths["/api/v1/volumes"]["get"] = {
      {"summary", "List volumes"},
      {"responses",
       {{"200", jsonOk("Volumes", {{"type", "object"},
                                   {"properties", {{"volumes", {{"type", "array"}, {"items", ref("VolumeSummary")}}}}}})}}}};
  paths["/api/v1/volumes"]["post"] = {
      {"summary", "Load a volume from the data directory (JSON) or from an uploaded file (binary, ?format=)"},
      {"parameters",
       json::array({json{{"name", "format"}, {"in", "query"}, {"required", false}, {"schema", {{"type", "string"}}}},
                    json{{"name", "id"}, {"in", "query"}, {"required", false}, {"schema", {{"type", "string"}}}}})},
      {"requestBody",
       {{"required", true},
        {"content",
         {{"application/json", {{"schema", ref("VolumeLoadRequest")}}},
          {"application/octet-stream", {{"schema", {{"type", "string"}, {"format", "binary"}}}}}}}}},
      {"responses",
       {{"201", jsonOk("The volume, registered", ref("VolumeDetails"))},
        {"400", errorResponse("Invalid request or a file that does not load")},
        {"403", errorResponse("Path outside the data directory")},
        {"404", errorResponse("No such file")},
        {"409", errorResponse("The id is taken")},
        {"413", errorResponse("Body too large")},
        {"415", errorResponse("Unsupported content type or volume format")},
        {"503", errorResponse("Busy")}}}};
  paths["/api/v1/volumes/{id}"]["get"] = {
      {"summary", "Volume details with histogram"},
      {"parameters", idParameter()},
      {"responses", {{"200", jsonOk("Details", ref("VolumeDetails"))}, {"404", errorResponse("Unknown volume")}}}};
  paths["/api/v1/volumes/{id}"]["delete"] = {
      {"summary", "Delete a volume; sessions showing it receive an error"},
      {"parameters", idParameter()},
      {"responses", {{"204", {{"description", "Deleted"}}}, {"404", errorResponse("Unknown volume")}}}};
  paths["/api/v1/render"]["post"] = {
      {"summary", "Render one frame"},
      {"requestBody", {{"required", true}, {"content", jsonContent(ref("RenderRequest"))}}},
      {"responses",
       {{"200",
         {{"description", "The image; X-Render-Ms and X-Encode-Ms give the times"},
          {"headers",
           {{"X-Render-Ms", {{"schema", {{"type", "number"}}}}}, {"X-Encode-Ms", {{"schema", {{"type", "number"}}}}}}},
          {"content",
           {{"image/jpeg", {{"schema", {{"type", "string"}, {"format", "binary"}}}}},
            {"image/png", {{"schema", {{"type", "string"}, {"format", "binary"}}}}}}}}},
        {"400", errorResponse("Invalid view description")},
        {"404", errorResponse("Unknown volume")},
        {"413", errorResponse("Body too large")},
        {"415", errorResponse("Not JSON")},
        {"503", errorResponse("Busy")}}}};
  paths["/api/v1/pick"]["post"] = {
      {"summary", "What a double-click at a pixel selects, and the lens it would open"},
      {"requestBody", {{"required", true}, {"content", jsonContent(ref("PickRequest"))}}},
      {"responses",
       {{"200", jsonOk("Pick result", ref("PickResult"))},
        {"400", errorResponse("Invalid request")},
        {"404", errorResponse("Unknown volume")},
        {"415", errorResponse("Not JSON")},
        {"503", errorResponse("Busy")}}}};
  paths["/api/v1/metrics"]["get"] = {
      {"summary", "Prometheus metrics"},
      {"responses",
       {{"200", {{"description", "Text exposition format"}, {"content", {{"text/plain", {{"schema", {{"type", "string"}}}}}}}}}}}};
  paths["/api/v1/openapi.json"]["get"] = {
      {"summary", "This document"}, {"responses", {{"200", jsonOk("OpenAPI 3 document", {{"type", "object"}})}}}};
  paths["/api/v1/session"]["get"] = {
      {"summary", "WebSocket session (PROTOCOL.md section 5); needs Upgrade: websocket"},
      {"responses",
       {{"101", {{"description", "Switching protocols"}}},
        {"426", errorResponse("Not an upgrade request")},
        {"503", errorResponse("Session limit reached")}}}};

  return json{{"openapi", "3.0.3"},
              {"info",
               {{"title", "unveil"},
                {"version", "1"},
                {"description", "Volume rendering with an obstruction-free lens. See PROTOCOL.md."}}},
              {"paths", paths},
              {"components", {{"schemas", schemas}}}};
}

}  // namespace

const json& openApiDocument() {
  static const json document = build();
  return document;
}

}  // namespace unveil::server
