// The OpenAPI document: the schemas of the bodies, and one operation per entry of the route table.
#include "server/openapi.h"

#include <algorithm>
#include <string>

#include "protocol/screening_vocabulary.h"
#include "server/router.h"

namespace unveil::server {

using nlohmann::json;

namespace openapi {

json ref(const char* schemaName) { return json{{"$ref", std::string("#/components/schemas/") + schemaName}}; }

json jsonOk(const char* description, const json& schema) {
  return json{{"description", description}, {"content", {{"application/json", {{"schema", schema}}}}}};
}

json errorResponse(const char* description) { return jsonOk(description, ref("Error")); }

json jsonBody(const json& schema) {
  return json{{"required", true}, {"content", {{"application/json", {{"schema", schema}}}}}};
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

json leaseTokenSchema() {
  return json{{"type", "string"}, {"minLength", 1}, {"maxLength", protocol::kMaxLeaseTokenBytes}};
}

}  // namespace openapi

namespace {

using namespace openapi;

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
            {"field", {{"type", "string"}, {"nullable", true}}}}}}}}}};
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
            {"spacingMm", vec3Schema()}}}}},
        {"calibration",
         {{"type", "object"},
          {"nullable", true},
          {"description", "Which value each material has in the scan, and the luggage palette placed there."},
          {"properties",
           {{"kind", {{"type", "string"}, {"enum", {"hounsfield", "packed", "profile"}}}},
            {"source", {{"type", "string"}}},
            {"materials", {{"type", "object"}, {"additionalProperties", {{"type", "number"}}}}},
            {"transferFunction", {{"type", "object"}}}}}}},
        {"framedBoxMm",
         {{"type", "object"},
          {"description", "The box the default camera frames (every volume but the demo)."},
          {"properties", {{"min", vec3Schema()}, {"max", vec3Schema()}}}}}}}};
  schemas["VolumeLoadRequest"] = {{"type", "object"},
                                  {"required", {"path"}},
                                  {"properties", {{"path", {{"type", "string"}}}, {"id", {{"type", "string"}}}}}};
  schemas["Health"] = {{"type", "object"},
                       {"properties",
                        {{"status", {{"type", "string"}, {"enum", {"ok", "unhealthy"}}}},
                         {"reason", {{"type", "string"}}},
                         {"longestRenderTurnMs", {{"type", "integer"}}},
                         {"volumeMemory",
                          {{"type", "object"},
                           {"properties", {{"usedBytes", {{"type", "integer"}}}, {"capacityBytes", {{"type", "integer"}}}}}}},
                         {"version", {{"type", "string"}}},
                         {"backend", {{"type", "string"}}},
                         {"volumes", {{"type", "integer"}}},
                         {"sessions", {{"type", "integer"}}},
                         {"jpegEncoder", {{"type", "string"}}},
                         {"audit",
                          {{"type", "object"},
                           {"properties", {{"verified", {{"type", "boolean"}}}, {"readOnly", {{"type", "boolean"}}}}}}},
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

  schemas["Identity"] = {{"type", "object"},
                         {"required", {"user", "role"}},
                         {"properties",
                          {{"user", {{"type", "string"}}},
                           {"role", {{"type", "string"}, {"enum", {"screener", "supervisor", "automation", "admin"}}}},
                           {"auth", {{"type", "string"}, {"enum", {"none", "tokens", "proxy"}}}}}}};

  // Screening (PROTOCOL.md section 6): the words and bounds from protocol/screening_vocabulary.h, as the parsers
  // check them (tests/server/openapi_test.cpp holds the two together).
  const json integer{{"type", "integer"}};
  const json verdict = enumSchema(protocol::kVerdictNames);
  const json text{{"type", "string"}};
  const json nullableInteger{{"type", "integer"}, {"nullable", true}};
  json pointMm = vec3Schema();
  pointMm["items"] = {{"type", "number"},
                      {"minimum", -protocol::kMaxMarkCoordinateMm},
                      {"maximum", protocol::kMaxMarkCoordinateMm}};
  // maxLength counts characters where the server counts bytes of UTF-8: the same for ASCII, looser past it.
  schemas["Mark"] = {{"type", "object"},
                     {"required", {"pointMm"}},
                     {"properties",
                      {{"pointMm", std::move(pointMm)},
                       {"label", enumSchema(protocol::kMarkLabelNames)},
                       {"note", {{"type", "string"}, {"maxLength", protocol::kMaxMarkNoteBytes}}}}}};
  schemas["Bag"] = {{"type", "object"},
                    {"required", {"id", "status", "level"}},
                    {"properties",
                     {{"id", integer},
                      {"createdMs", integer},
                      {"source", enumSchema(protocol::kBagSourceNames)},
                      {"fileName", text},
                      {"format", text},
                      {"metadata",
                       {{"type", "object"},
                        {"properties",
                         {{"scanner", text}, {"flight", text}, {"scanTimeMs", integer}, {"extra", {{"type", "object"}}}}}}},
                      {"status", enumSchema(protocol::kBagStatusNames)},
                      {"level", integer},
                      {"queuedMs", integer},
                      {"rejectReason", text},
                      {"holder",
                       {{"type", "object"},
                        {"properties",
                         {{"user", text}, {"role", text}, {"assignedMs", integer}, {"leaseExpiresMs", integer}}}}},
                      {"finalVerdict", verdict},
                      {"decidedMs", integer}}}};
  schemas["Decision"] = {{"type", "object"},
                         {"properties",
                          {{"id", integer},
                           {"bag", integer},
                           {"level", integer},
                           {"user", text},
                           {"role", text},
                           {"verdict", verdict},
                           {"assignedMs", integer},
                           {"decidedMs", integer},
                           {"durationMs", integer},
                           {"marks", {{"type", "array"}, {"items", ref("Mark")}}}}}};
  schemas["DecisionRequest"] = {{"type", "object"},
                                {"required", {"leaseToken", "verdict"}},
                                {"properties",
                                 {{"leaseToken", leaseTokenSchema()},
                                  {"verdict", verdict},
                                  {"marks",
                                   {{"type", "array"},
                                    {"maxItems", protocol::kMaxMarksPerDecision},
                                    {"items", ref("Mark")}}}}}};
  // A decision scored on a projected threat (PROTOCOL.md 6.6): what the client needs to tell the screener, open the
  // lens on the threat and draw its outline.
  schemas["ThreatResult"] = {
      {"type", "object"},
      {"required", {"threat", "title", "hit", "centerMm", "radiusMm", "pointMm", "outlineMm", "hitMarginMm", "message"}},
      {"properties",
       {{"threat", text},
        {"title", text},
        {"hit", {{"type", "boolean"}}},
        {"centerMm", vec3Schema()},
        {"radiusMm", {{"type", "number"}, {"minimum", 0}}},
        {"pointMm", vec3Schema()},
        {"outlineMm", {{"type", "array"}, {"minItems", 8}, {"maxItems", 8}, {"items", vec3Schema()}}},
        {"nearestMark", nullableInteger},
        {"nearestMarkMm", {{"type", "number"}, {"minimum", 0}, {"nullable", true}}},
        {"hitMarginMm", {{"type", "number"}}},
        {"message", text}}}};
  const json levelCounts{{"type", "object"},
                         {"properties", {{"queued", integer}, {"assigned", integer}, {"oldestQueuedMs", nullableInteger}}}};
  schemas["QueueCounts"] = {{"type", "object"},
                            {"properties",
                             {{"level1", levelCounts},
                              {"level2", levelCounts},
                              {"decidedClear", integer},
                              {"decidedSuspect", integer},
                              {"rejected", integer}}}};
  schemas["AuditRecord"] = {{"type", "object"},
                            {"properties",
                             {{"seq", integer},
                              {"timeMs", integer},
                              {"time", text},
                              {"user", text},
                              {"role", text},
                              {"bag", nullableInteger},
                              {"action", text},
                              {"payload", {{"type", "object"}}},
                              {"prevHash", text},
                              {"hash", text}}}};

  // Access comes from the route table: open routes need no credential; the others name their roles and may
  // answer 401 and 403.
  json paths;
  for (const Route& route : apiRoutes()) {
    std::string method(route.method);
    std::transform(method.begin(), method.end(), method.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    json operation = route.describe();
    if (route.open) {
      operation["security"] = json::array();
    } else {
      json roles = json::array();
      for (const session::Role role : {session::Role::kScreener, session::Role::kSupervisor,
                                       session::Role::kAutomation, session::Role::kAdmin}) {
        if (route.roles & session::roleBit(role)) roles.push_back(session::roleName(role));
      }
      operation["x-unveil-roles"] = roles;
      operation["responses"]["401"] = openapi::errorResponse("Not signed in");
      operation["responses"]["403"] = openapi::errorResponse("The caller's role may not do this, or the Origin or Host is refused");
    }
    paths[std::string(route.path)][method] = operation;
  }

  return json{{"openapi", "3.0.3"},
              {"info",
               {{"title", "unveil"},
                {"version", "1"},
                {"description", "Volume rendering with an obstruction-free lens. See PROTOCOL.md."}}},
              {"paths", paths},
              {"security", json::array({json{{"bearerToken", json::array()}}, json{{"sessionCookie", json::array()}}})},
              {"components",
               {{"schemas", schemas},
                {"securitySchemes",
                 {{"bearerToken", {{"type", "http"}, {"scheme", "bearer"}, {"description", "An API token from the tokens file"}}},
                  {"sessionCookie", {{"type", "apiKey"}, {"in", "cookie"}, {"name", "unveil_session"},
                                     {"description", "Set by POST /api/v1/login"}}}}}}}};
}

}  // namespace

const json& openApiDocument() {
  static const json document = build();
  return document;
}

}  // namespace unveil::server
