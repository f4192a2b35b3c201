// The route table: each REST route with its handler (body and content-type checks, the call into the services,
// the response) and its OpenAPI operation.
#include <algorithm>
#include <cstdio>

#include "protocol/json_guard.h"
#include "protocol/rest_messages.h"
#include "protocol/session_messages.h"
#include "server/openapi.h"
#include "server/router.h"

namespace unveil::server {

namespace ec = protocol::error_code;
using nlohmann::json;
using session::ApiError;

namespace {

std::string lowercase(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

// The media type without parameters ("application/json; charset=utf-8" -> "application/json").
std::string mediaType(const HttpRequest& request) {
  const auto it = request.find(http::field::content_type);
  if (it == request.end()) return {};
  std::string_view value(it->value().data(), it->value().size());
  value = value.substr(0, value.find(';'));
  while (!value.empty() && value.back() == ' ') value.remove_suffix(1);
  while (!value.empty() && value.front() == ' ') value.remove_prefix(1);
  return lowercase(value);
}

void requireJson(const HttpRequest& request) {
  if (mediaType(request) != kJsonContentType) {
    throw ApiError(415, ec::kUnsupportedMediaType, "the body must be application/json");
  }
}

std::string formatMs(double ms) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3f", ms);
  return text;
}

json parseBody(const RouteCall& call) {
  const protocol::ProtocolLimits& limits = call.services.limits().protocol;
  return protocol::parseJsonLimited(call.request.body(), limits);
}

HttpResponse ok(const RouteCall& call, const json& body, unsigned status = 200) {
  return jsonResponse(status, body, call.request.version(), call.request.keep_alive());
}

// ---- handlers ----

// 503 when the server is not healthy (a stuck render worker), so that an orchestrator's probe restarts it.
HttpResponse getHealth(const RouteCall& call) {
  const json health = call.services.health();
  return ok(call, health, health.value("status", "") == "ok" ? 200 : 503);
}

HttpResponse getVolumes(const RouteCall& call) { return ok(call, call.services.listVolumes()); }

HttpResponse postVolumes(const RouteCall& call) {
  const protocol::ProtocolLimits& limits = call.services.limits().protocol;
  const std::string type = mediaType(call.request);
  if (type == kJsonContentType) {
    const auto body = protocol::parseVolumeLoadRequest(parseBody(call), limits);
    return ok(call, call.services.loadVolume(body), 201);
  }
  if (type != "application/octet-stream") {
    throw ApiError(415, ec::kUnsupportedMediaType,
                   "POST /api/v1/volumes takes application/json ({\"path\": ...}) or application/octet-stream "
                   "(the file, with ?format=)");
  }
  const auto format = queryParameter(call.query, "format");
  if (!format || format->empty()) throw ApiError(400, ec::kMissingField, "an upload needs ?format=", "format");
  const auto id = queryParameter(call.query, "id");
  if (id && !protocol::isValidVolumeId(*id)) {
    throw ApiError(400, ec::kInvalidField, "id must be 1 to 64 of A-Z a-z 0-9 . _ - (not starting with '.')", "id");
  }
  return ok(call, call.services.uploadVolume(call.request.body(), *format, id), 201);
}

HttpResponse getVolume(const RouteCall& call) { return ok(call, call.services.volumeDetails(call.param)); }

HttpResponse deleteVolume(const RouteCall& call) {
  call.services.deleteVolume(call.param);
  HttpResponse res{http::status::no_content, call.request.version()};
  res.keep_alive(call.request.keep_alive());
  return res;
}

HttpResponse postRender(const RouteCall& call) {
  requireJson(call.request);
  const auto body = protocol::parseRenderRequest(parseBody(call), call.services.limits().protocol);
  const EncodedImage image = call.services.render(body, session::CallContext{call.caller.clientGone});
  HttpResponse res{http::status::ok, call.request.version()};
  res.set(http::field::content_type, std::string(protocol::imageFormatContentType(body.format)));
  res.set(http::field::cache_control, "no-store");
  res.set("X-Render-Ms", formatMs(image.stats.renderMs));
  res.set("X-Encode-Ms", formatMs(image.encodeMs));
  res.keep_alive(call.request.keep_alive());
  res.body().assign(image.bytes.begin(), image.bytes.end());
  res.prepare_payload();
  return res;
}

HttpResponse postPick(const RouteCall& call) {
  requireJson(call.request);
  const auto body = protocol::parsePickRequest(parseBody(call), call.services.limits().protocol);
  return ok(call, call.services.pick(body, session::CallContext{call.caller.clientGone}));
}

HttpResponse getMetrics(const RouteCall& call) {
  HttpResponse res{http::status::ok, call.request.version()};
  res.set(http::field::content_type, "text/plain; version=0.0.4; charset=utf-8");
  res.keep_alive(call.request.keep_alive());
  res.body() = call.services.metricsText();
  res.prepare_payload();
  return res;
}

HttpResponse getOpenApi(const RouteCall& call) { return ok(call, openApiDocument()); }

HttpResponse postLogin(const RouteCall& call) {
  requireJson(call.request);
  return call.access.login(call.request, call.caller);
}

HttpResponse postLogout(const RouteCall& call) { return call.access.logout(call.request); }

HttpResponse getWhoami(const RouteCall& call) {
  const session::Identity& identity = *call.caller.identity;
  return ok(call, json{{"user", identity.user},
                       {"role", session::roleName(identity.role)},
                       {"auth", authModeName(call.access.config().mode)}});
}

HttpResponse getSession(const RouteCall& call) {
  HttpResponse res = errorResponse(426, ec::kInvalidField,
                                   "this is the WebSocket session endpoint; send an Upgrade: websocket request",
                                   call.request.version(), call.request.keep_alive());
  res.set(http::field::upgrade, "websocket");
  return res;
}

// ---- OpenAPI operations ----

using namespace openapi;

json describeHealth() {
  return {{"summary", "Server status"},
          {"responses",
           {{"200", jsonOk("Healthy", ref("Health"))},
            {"503", jsonOk("Unhealthy: a render worker is stuck (status \"unhealthy\", with a reason)", ref("Health"))}}}};
}

json describeVolumes() {
  return {{"summary", "List volumes"},
          {"responses",
           {{"200", jsonOk("Volumes", {{"type", "object"},
                                       {"properties", {{"volumes", {{"type", "array"}, {"items", ref("VolumeSummary")}}}}}})}}}};
}

json describeLoadVolume() {
  return {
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
        {"503", errorResponse("Busy")},
        {"507", errorResponse("The render backend cannot hold the volume")}}}};
}

json describeVolume() {
  return {{"summary", "Volume details with histogram"},
          {"parameters", idParameter()},
          {"responses", {{"200", jsonOk("Details", ref("VolumeDetails"))}, {"404", errorResponse("Unknown volume")}}}};
}

json describeDeleteVolume() {
  return {{"summary", "Delete a volume; sessions showing it receive an error"},
          {"parameters", idParameter()},
          {"responses", {{"204", {{"description", "Deleted"}}}, {"404", errorResponse("Unknown volume")}}}};
}

json describeRender() {
  return {{"summary", "Render one frame"},
          {"requestBody", jsonBody(ref("RenderRequest"))},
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
            {"422", errorResponse("too_much_work: the view's work bound exceeds the render budget")},
            {"503", errorResponse("busy (queue full, with Retry-After) or deadline_exceeded")}}}};
}

json describePick() {
  return {{"summary", "What a double-click at a pixel selects, and the lens it would open"},
          {"requestBody", jsonBody(ref("PickRequest"))},
          {"responses",
           {{"200", jsonOk("Pick result", ref("PickResult"))},
            {"400", errorResponse("Invalid request")},
            {"404", errorResponse("Unknown volume")},
            {"415", errorResponse("Not JSON")},
            {"503", errorResponse("Busy")}}}};
}

json describeMetrics() {
  return {{"summary", "Prometheus metrics"},
          {"responses",
           {{"200",
             {{"description", "Text exposition format"}, {"content", {{"text/plain", {{"schema", {{"type", "string"}}}}}}}}}}}};
}

json describeOpenApi() {
  return {{"summary", "This document"}, {"responses", {{"200", jsonOk("OpenAPI 3 document", {{"type", "object"}})}}}};
}

json describeLogin() {
  return {{"summary", "Sign in with an API token: sets the HttpOnly, SameSite=Strict session cookie"},
          {"requestBody",
           jsonBody({{"type", "object"}, {"required", {"token"}}, {"properties", {{"token", {{"type", "string"}}}}}})},
          {"responses",
           {{"200", jsonOk("Signed in; Set-Cookie carries the session", ref("Identity"))},
            {"400", errorResponse("Not a token body, or the server does not sign in with tokens")},
            {"401", errorResponse("The token is not valid")},
            {"429", errorResponse("Too many failed attempts from this address")}}}};
}

json describeLogout() {
  return {{"summary", "Sign out: forgets the session cookie"},
          {"responses", {{"204", {{"description", "Signed out"}}}}}};
}

json describeWhoami() {
  return {{"summary", "Who the caller is, and how this server signs callers in"},
          {"responses", {{"200", jsonOk("The caller", ref("Identity"))}, {"401", errorResponse("Not signed in")}}}};
}

json describeSession() {
  return {{"summary", "WebSocket session (PROTOCOL.md section 5); needs Upgrade: websocket"},
          {"responses",
           {{"101", {{"description", "Switching protocols"}}},
            {"426", errorResponse("Not an upgrade request")},
            {"503", errorResponse("Session limit reached")}}}};
}

using session::Role;
using session::roleBit;
constexpr session::RoleSet kAny = session::kAnyRole;
constexpr session::RoleSet kAdmin = roleBit(Role::kAdmin);
constexpr session::RoleSet kOperators = roleBit(Role::kSupervisor) | roleBit(Role::kAutomation) | roleBit(Role::kAdmin);

}  // namespace

const std::vector<Route>& apiRoutes() {
  // method, path, heavy, open, roles, handler, description
  static const std::vector<Route> routes{
      {"GET", "/api/v1/health", false, true, kAny, getHealth, describeHealth},
      {"POST", "/api/v1/login", false, true, kAny, postLogin, describeLogin},
      {"POST", "/api/v1/logout", false, true, kAny, postLogout, describeLogout},
      {"GET", "/api/v1/whoami", false, false, kAny, getWhoami, describeWhoami},
      {"GET", "/api/v1/volumes", false, false, kAny, getVolumes, describeVolumes},
      {"POST", "/api/v1/volumes", true, false, kAdmin, postVolumes, describeLoadVolume},
      {"GET", "/api/v1/volumes/{id}", false, false, kAny, getVolume, describeVolume},
      {"DELETE", "/api/v1/volumes/{id}", true, false, kAdmin, deleteVolume, describeDeleteVolume},
      {"POST", "/api/v1/render", true, false, kAny, postRender, describeRender},
      {"POST", "/api/v1/pick", true, false, kAny, postPick, describePick},
      {"GET", "/api/v1/metrics", false, false, kOperators, getMetrics, describeMetrics},
      {"GET", "/api/v1/openapi.json", false, true, kAny, getOpenApi, describeOpenApi},
      {"GET", "/api/v1/session", false, false, kAny, getSession, describeSession},
  };
  return routes;
}

}  // namespace unveil::server
