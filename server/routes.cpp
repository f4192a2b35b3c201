// The route table: each REST route with its handler (body and content-type checks, the call into the services,
// the response) and its OpenAPI operation.
#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstdio>

#include "protocol/json_guard.h"
#include "protocol/multipart.h"
#include "protocol/rest_messages.h"
#include "protocol/screening_messages.h"
#include "protocol/session_messages.h"
#include "protocol/utc_time.h"
#include "server/openapi.h"
#include "server/router.h"
#include "session/metrics.h"
#include "session/screening_service.h"
#include "session/screening_session.h"
#include "session/screening_terms.h"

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

// 503 when the server is not healthy (a stuck render worker), so that an orchestrator's probe restarts it. A store
// open read-only (its audit trail broken, --allow-broken-audit) is said under "audit", with 200: restarting would
// not mend it.
HttpResponse getHealth(const RouteCall& call) {
  json health = call.services.health();
  if (call.screening != nullptr) health["audit"] = call.screening->auditHealth();
  return ok(call, health, health.value("status", "") == "ok" ? 200 : 503);
}

// The work's view of its caller: whether the client went, and who it is (volumes it may not see stay unknown).
session::CallContext callContext(const RouteCall& call) {
  return session::CallContext{call.caller.clientGone, call.caller.identity ? &*call.caller.identity : nullptr};
}

HttpResponse getVolumes(const RouteCall& call) { return ok(call, call.services.listVolumes(callContext(call))); }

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

HttpResponse getVolume(const RouteCall& call) {
  return ok(call, call.services.volumeDetails(call.param, callContext(call)));
}

HttpResponse deleteVolume(const RouteCall& call) {
  call.services.deleteVolume(call.param);
  HttpResponse res{http::status::no_content, call.request.version()};
  res.keep_alive(call.request.keep_alive());
  return res;
}

HttpResponse postRender(const RouteCall& call) {
  requireJson(call.request);
  const auto body = protocol::parseRenderRequest(parseBody(call), call.services.limits().protocol);
  const EncodedImage image = call.services.render(body, callContext(call));
  if (call.screening != nullptr && call.caller.identity) {
    if (const auto bag = session::bagIdOfVolume(body.volume)) {
      call.screening->shownOverRest().frame(*bag, call.caller.identity->user, body.view.lens.has_value(),
                                            session::screeningNowMs());
    }
  }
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
  return ok(call, call.services.pick(body, callContext(call)));
}

HttpResponse getMetrics(const RouteCall& call) {
  HttpResponse res{http::status::ok, call.request.version()};
  res.set(http::field::content_type, "text/plain; version=0.0.4; charset=utf-8");
  res.keep_alive(call.request.keep_alive());
  res.body() = call.services.metricsText();
  if (call.screening != nullptr) {
    res.body() += session::screeningGaugesText(call.screening->store(), call.screening->inboxListings(),
                                               session::screeningNowMs());
  }
  res.prepare_payload();
  return res;
}

HttpResponse getOpenApi(const RouteCall& call) { return ok(call, openApiDocument()); }

HttpResponse postLogin(const RouteCall& call) {
  requireJson(call.request);
  return call.access.login(call.request, call.caller);
}

HttpResponse postLogout(const RouteCall& call) { return call.access.logout(call.request, call.caller); }

HttpResponse getWhoami(const RouteCall& call) {
  const session::Identity& identity = *call.caller.identity;
  return ok(call, json{{"user", identity.user},
                       {"role", session::roleName(identity.role)},
                       {"auth", authModeName(call.access.config().mode)}});
}

// ---- tokens (--auth tokens): the file is rewritten, the secret shown once

json tokenJson(const session::TokenEntry& entry) {
  json out{{"id", entry.id}, {"user", entry.user}, {"role", session::roleName(entry.role)}};
  if (!entry.note.empty()) out["note"] = entry.note;
  return out;
}

HttpResponse getTokens(const RouteCall& call) {
  json tokens = json::array();
  for (const session::TokenEntry& entry : call.access.tokens()) tokens.push_back(tokenJson(entry));
  return ok(call, json{{"tokens", std::move(tokens)}});
}

// {"user": NAME, "role": ROLE[, "note": TEXT]}
HttpResponse postTokens(const RouteCall& call) {
  requireJson(call.request);
  const json body = parseBody(call);
  if (!body.is_object()) throw ApiError(400, ec::kWrongType, "the body must be {\"user\": ..., \"role\": ...}");
  for (const auto& [key, value] : body.items()) {
    if (key != "user" && key != "role" && key != "note") {
      throw ApiError(400, ec::kUnknownField, "unknown field (allowed: user, role, note)", key);
    }
    if (!value.is_string()) throw ApiError(400, ec::kWrongType, key + " must be a string", key);
  }
  for (const char* key : {"user", "role"}) {
    if (!body.contains(key)) throw ApiError(400, ec::kMissingField, std::string(key) + " is required", key);
  }
  const auto role = session::parseRole(body["role"].get<std::string>());
  if (!role) throw ApiError(400, ec::kInvalidField, "role must be screener, supervisor, automation or admin", "role");
  const auto added = call.access.addToken(*call.caller.identity, body["user"].get<std::string>(), *role,
                                          body.value("note", std::string()));
  json out = tokenJson(added.entry);
  out["token"] = added.token;
  out["recorded"] = added.recorded;
  HttpResponse res = ok(call, out, 201);
  res.set(http::field::cache_control, "no-store");
  return res;
}

HttpResponse deleteToken(const RouteCall& call) {
  const auto revoked = call.access.revokeToken(*call.caller.identity, call.param);
  const auto& removed = revoked.change.changes.removed;
  json out = removed.empty() ? json{{"id", call.param}} : tokenJson(removed.front());
  out["loginsEnded"] = revoked.change.loginsEnded;
  out["sessionsClosed"] = revoked.change.sessionsClosed;
  out["recorded"] = revoked.recorded;
  return ok(call, out);
}

HttpResponse getSession(const RouteCall& call) {
  HttpResponse res = errorResponse(426, ec::kInvalidField,
                                   "this is the WebSocket session endpoint; send an Upgrade: websocket request",
                                   call.request.version(), call.request.keep_alive());
  res.set(http::field::upgrade, "websocket");
  return res;
}

// ---- screening ----

session::ScreeningService& screening(const RouteCall& call) {
  if (call.screening == nullptr) {
    // Only servers embedded without a store (tests, tools) lack it: unveil serve always opens one.
    throw ApiError(503, "store_unavailable", "this server runs without a screening store");
  }
  return *call.screening;
}

// A positive decimal integer of at most `hi` from the path or the query.
std::int64_t readId(std::string_view text, std::string_view field, std::int64_t hi) {
  std::int64_t value = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || error != std::errc() || end != text.data() + text.size() || value < 1 || value > hi) {
    throw ApiError(400, ec::kOutOfRange,
                   std::string(field) + " must be an integer in [1, " + std::to_string(hi) + "]", std::string(field));
  }
  return value;
}

std::optional<std::int64_t> integerQuery(const RouteCall& call, std::string_view name, std::int64_t hi) {
  const auto text = queryParameter(call.query, name);
  if (!text) return std::nullopt;
  return readId(*text, name, hi);
}

std::optional<screening::TimeMs> timeQuery(const RouteCall& call, std::string_view name) {
  const auto text = queryParameter(call.query, name);
  if (!text) return std::nullopt;
  const auto ms = protocol::parseUtcMs(*text);
  if (!ms) {
    throw ApiError(400, ec::kInvalidField,
                   std::string(name) + " must be a UTC time (2026-12-14, 2026-12-14T09:30:00Z, " +
                       "2026-12-14T09:30:00.250Z) or milliseconds since 1970",
                   std::string(name));
  }
  return ms;
}

int limitQuery(const RouteCall& call) {
  return static_cast<int>(integerQuery(call, "limit", protocol::kMaxPageLimit).value_or(protocol::kDefaultPageLimit));
}

// An optional JSON body: empty means {}.
json optionalBody(const RouteCall& call) {
  if (call.request.body().empty()) return json(nullptr);
  requireJson(call.request);
  return parseBody(call);
}

// A scan as one file (?format=), a zip of DICOM or DICOS files, or the same files as multipart/form-data.
HttpResponse postBags(const RouteCall& call) {
  session::ScreeningService& service = screening(call);
  screening::BagMetadata metadata;
  metadata.scanner = queryParameter(call.query, "scanner");
  metadata.flight = queryParameter(call.query, "flight");
  metadata.scanTimeMs = timeQuery(call, "scanTime");
  const std::string type = mediaType(call.request);
  const auto format = queryParameter(call.query, "format");
  session::UploadReply reply;
  if (type == "multipart/form-data") {
    const auto header = call.request.find(http::field::content_type);
    std::string boundary;
    try {
      boundary = protocol::multipartBoundary(std::string_view(header->value().data(), header->value().size()));
    } catch (const protocol::ProtocolError& e) {
      throw ApiError(415, e);
    }
    protocol::MultipartLimits limits;
    limits.maxParts = service.settings().uploadArchive.maxFiles;
    const std::vector<protocol::MultipartPart> parts = protocol::parseMultipart(call.request.body(), boundary, limits);
    std::vector<UploadedFile> files;
    files.reserve(parts.size());
    for (const protocol::MultipartPart& part : parts) files.push_back(UploadedFile{part.fileName, part.bytes});
    reply = service.uploadBagFiles(files, metadata, *call.caller.identity);
  } else if (type == "application/zip") {
    if (format && *format != "zip") throw ApiError(400, ec::kInvalidField, "application/zip is format zip", "format");
    reply = service.uploadBag(call.request.body(), "zip", metadata, *call.caller.identity);
  } else if (type == "application/octet-stream" || type == "application/dicom") {
    if (!format || format->empty()) {
      throw ApiError(400, ec::kMissingField,
                     "an upload needs ?format= (" + session::ScreeningIntake::uploadFormatNames() + ")", "format");
    }
    reply = service.uploadBag(call.request.body(), *format, metadata, *call.caller.identity);
  } else {
    throw ApiError(415, ec::kUnsupportedMediaType,
                   "POST /api/v1/bags takes one scan as application/octet-stream (or application/dicom) with ?format= (" +
                       session::ScreeningIntake::uploadFormatNames() +
                       "), a zip of DICOM or DICOS files as application/zip, or those files as multipart/form-data");
  }
  return ok(call, reply.body, reply.status);
}

HttpResponse getBags(const RouteCall& call) {
  std::optional<screening::BagStatus> status;
  if (const auto text = queryParameter(call.query, "status")) {
    status = screening::parseBagStatus(*text);
    if (!status) {
      throw ApiError(400, ec::kInvalidField,
                     "status must be " + protocol::joinedNames(protocol::kBagStatusNames, " or "), "status");
    }
  }
  return ok(call, screening(call).queueSummary(status, integerQuery(call, "after", INT64_MAX), limitQuery(call)));
}

HttpResponse postBagsNext(const RouteCall& call) {
  const auto request = protocol::parseNextBagRequest(optionalBody(call));
  return ok(call, protocol::toJson(screening(call).nextBag(*call.caller.identity, request)));
}

HttpResponse getBag(const RouteCall& call) {
  return ok(call, screening(call).bagHistory(readId(call.param, "id", INT64_MAX)));
}

HttpResponse getBagReplay(const RouteCall& call) {
  std::optional<std::string> user;
  if (const auto text = queryParameter(call.query, "user")) user = std::string(*text);
  return ok(call, screening(call).replayFrames(readId(call.param, "id", INT64_MAX), user));
}

HttpResponse getBagReplayFrame(const RouteCall& call) {
  const auto seq = integerQuery(call, "seq", INT64_MAX);
  if (!seq) throw ApiError(400, ec::kMissingField, "seq is required: the still frame record to render again", "seq");
  const auto replayed = screening(call).replayFrame(readId(call.param, "id", INT64_MAX), *seq, callContext(call));
  HttpResponse res{http::status::ok, call.request.version()};
  res.set(http::field::content_type, "image/png");
  res.set(http::field::cache_control, "no-store");
  res.set("X-Recorded-Sha256", replayed.still.pixelSha256);
  res.set("X-Replayed-Sha256", replayed.replayedSha256);
  res.set("X-Pixels-Match", replayed.replayedSha256 == replayed.still.pixelSha256 ? "true" : "false");
  res.set("X-Render-Ms", formatMs(replayed.png.stats.renderMs));
  res.keep_alive(call.request.keep_alive());
  res.body().assign(replayed.png.bytes.begin(), replayed.png.bytes.end());
  res.prepare_payload();
  return res;
}

HttpResponse postDecision(const RouteCall& call) {
  requireJson(call.request);
  const screening::BagId id = readId(call.param, "id", INT64_MAX);
  const auto request = protocol::parseDecisionRequest(parseBody(call), true);
  session::ScreeningService& service = screening(call);
  const std::string& user = call.caller.identity->user;
  return ok(call, protocol::toJson(session::decideBag(service, *call.caller.identity, id, request,
                                                      service.shownOverRest().shownTo(id, user, session::screeningNowMs()))));
}

HttpResponse getBagAlarms(const RouteCall& call) {
  return ok(call, protocol::toJson(screening(call).bagAlarms(readId(call.param, "id", INT64_MAX), *call.caller.identity)));
}

HttpResponse postBagAlarm(const RouteCall& call) {
  requireJson(call.request);
  const screening::BagId id = readId(call.param, "id", INT64_MAX);
  const auto request = protocol::parseAlarmAnswerRequest(parseBody(call), true);
  session::ScreeningService& service = screening(call);
  const std::string& user = call.caller.identity->user;
  return ok(call, protocol::toJson(session::answerBagAlarm(service, *call.caller.identity, id, request,
                                                           service.shownOverRest().shownTo(id, user, session::screeningNowMs()))));
}

HttpResponse getBagTdr(const RouteCall& call) {
  const screening::BagId id = readId(call.param, "id", INT64_MAX);
  // type=operator (the default): the final decision; type=machine: the server's own alarms.
  const std::string type = queryParameter(call.query, "type").value_or("operator");
  if (type != "operator" && type != "machine") {
    throw ApiError(400, ec::kInvalidField, "type must be operator or machine", "type");
  }
  const bool machine = type == "machine";
  const std::string report = machine ? screening(call).machineReport(id) : screening(call).operatorReport(id);
  HttpResponse res{http::status::ok, call.request.version()};
  res.set(http::field::content_type, "application/dicom");
  res.set(http::field::content_disposition, "attachment; filename=\"bag-" + std::to_string(id) +
                                                (machine ? "-machine-tdr.dcs\"" : "-tdr.dcs\""));
  res.set(http::field::cache_control, "no-store");
  res.keep_alive(call.request.keep_alive());
  res.body() = report;
  res.prepare_payload();
  return res;
}

HttpResponse postLease(const RouteCall& call) {
  requireJson(call.request);
  const screening::BagId id = readId(call.param, "id", INT64_MAX);
  const auto request = protocol::parseLeaseRenewalRequest(parseBody(call));
  return ok(call, protocol::toJson(screening(call).renewLease(id, *call.caller.identity, request.leaseToken)));
}

HttpResponse getAudit(const RouteCall& call) {
  screening::AuditFilter filter;
  filter.bagId = integerQuery(call, "bag", INT64_MAX);
  filter.user = queryParameter(call.query, "user");
  filter.fromMs = timeQuery(call, "from");
  filter.toMs = timeQuery(call, "to");
  filter.afterSeq = integerQuery(call, "after", INT64_MAX);
  filter.limit = limitQuery(call);
  return ok(call, screening(call).audit(filter));
}

HttpResponse getAuditHead(const RouteCall& call) { return ok(call, screening(call).auditHead()); }

// The period of a supervisor's query: ?from= and ?to=, by default the day before now.
std::pair<screening::TimeMs, screening::TimeMs> periodQuery(const RouteCall& call) {
  constexpr screening::TimeMs kDayMs = 24 * 3600 * 1000;
  const screening::TimeMs now = std::chrono::duration_cast<std::chrono::milliseconds>(
                                    std::chrono::system_clock::now().time_since_epoch())
                                    .count();
  const screening::TimeMs to = timeQuery(call, "to").value_or(now + 1);
  return {timeQuery(call, "from").value_or(to - kDayMs), to};
}

HttpResponse getStats(const RouteCall& call) {
  const auto [from, to] = periodQuery(call);
  const auto format = queryParameter(call.query, "format");
  if (format && *format != "json" && *format != "csv") {
    throw ApiError(400, ec::kInvalidField, "format must be json or csv", "format");
  }
  if (!format || *format == "json") return ok(call, screening(call).stats(from, to));
  HttpResponse res{http::status::ok, call.request.version()};
  res.set(http::field::content_type, "text/csv; charset=utf-8");
  res.set(http::field::content_disposition, "attachment; filename=\"unveil-screeners.csv\"");
  res.keep_alive(call.request.keep_alive());
  res.body() = screening(call).statsCsv(from, to);
  res.prepare_payload();
  return res;
}

HttpResponse getScreeners(const RouteCall& call) {
  const auto [from, to] = periodQuery(call);
  return ok(call, screening(call).screeners(from, to));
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
  return {{"summary", "Sign out: ends the login of the session cookie and closes the sessions opened with it"},
          {"responses", {{"204", {{"description", "Signed out"}}}}}};
}

json describeWhoami() {
  return {{"summary", "Who the caller is, and how this server signs callers in"},
          {"responses", {{"200", jsonOk("The caller", ref("Identity"))}, {"401", errorResponse("Not signed in")}}}};
}

json tokenSchema() {
  return {{"type", "object"},
          {"properties",
           {{"id", {{"type", "string"}}},
            {"user", {{"type", "string"}}},
            {"role", {{"type", "string"}, {"enum", {"screener", "supervisor", "automation", "admin"}}}},
            {"note", {{"type", "string"}}}}}};
}

const json kTokenErrors{
    {"400", errorResponse("Bad body, or the server does not sign callers in with tokens")},
    {"403", errorResponse("A supervisor manages screener tokens (and revokes their own) only")},
    {"503", errorResponse("tokens_file_unusable: the tokens file does not read or cannot be written; nothing changed")}};

json describeTokens() {
  json responses{{"200", jsonOk("The tokens the server takes (never their secrets or hashes)",
                                {{"type", "object"},
                                 {"properties", {{"tokens", {{"type", "array"}, {"items", tokenSchema()}}}}}})}};
  responses.update(kTokenErrors);
  return {{"summary", "List the API tokens of the tokens file"}, {"responses", responses}};
}

json describeAddToken() {
  json created = tokenSchema();
  created["properties"]["token"] = {{"type", "string"}, {"description", "the token, shown this once"}};
  created["properties"]["recorded"] = {{"type", "boolean"}, {"description", "its audit record was written"}};
  json responses{{"201", jsonOk("The token, added to the tokens file", created)},
                 {"409", errorResponse("The tokens file holds as many tokens as it may")}};
  responses.update(kTokenErrors);
  return {{"summary", "Add an API token: written to the tokens file, taken at once; the token is in this answer only"},
          {"requestBody",
           jsonBody({{"type", "object"},
                     {"required", {"user", "role"}},
                     {"properties",
                      {{"user", {{"type", "string"}, {"maxLength", session::kMaxUserNameBytes}}},
                       {"role", tokenSchema()["properties"]["role"]},
                       {"note", {{"type", "string"}, {"maxLength", session::TokenEntry::kMaxNoteBytes}}}}}})},
          {"responses", responses}};
}

json describeRevokeToken() {
  json revoked = tokenSchema();
  revoked["properties"]["loginsEnded"] = {{"type", "integer"}};
  revoked["properties"]["sessionsClosed"] = {{"type", "integer"}};
  revoked["properties"]["recorded"] = {{"type", "boolean"}};
  json responses{{"200", jsonOk("Revoked: removed from the file, refused from now on, its logins and sessions ended",
                                revoked)},
                 {"404", errorResponse("No token with that id")}};
  responses.update(kTokenErrors);
  return {{"summary", "Revoke an API token"},
          {"parameters",
           json::array({json{{"name", "id"}, {"in", "path"}, {"required", true}, {"schema", {{"type", "string"}}},
                             {"description", "the token's id (the part between unveil_ and the dot)"}}})},
          {"responses", responses}};
}

json describeSession() {
  return {{"summary", "WebSocket session (PROTOCOL.md section 5); needs Upgrade: websocket"},
          {"responses",
           {{"101", {{"description", "Switching protocols"}}},
            {"426", errorResponse("Not an upgrade request")},
            {"503", errorResponse("Session limit reached")}}}};
}

json queryDescription(const char* name, const json& schema, const char* description) {
  return json{{"name", name}, {"in", "query"}, {"required", false}, {"schema", schema}, {"description", description}};
}

json bagIdParameter() {
  return json::array({json{{"name", "id"}, {"in", "path"}, {"required", true}, {"schema", {{"type", "integer"}, {"minimum", 1}}}}});
}

const json kScreeningErrors{{"409", errorResponse("The lease is lost or expired, the bag is decided or rejected")},
                            {"503", errorResponse("The store cannot be reached, or no room for another resident bag")}};

json describePostBags() {
  const json binary{{"schema", {{"type", "string"}, {"format", "binary"}}}};
  const json files{{"type", "array"}, {"items", {{"type", "string"}, {"format", "binary"}}}};
  const json parts{{"schema", {{"type", "object"}, {"properties", {{"files", files}}}}}};
  const json content{{"application/octet-stream", binary},
                     {"application/dicom", binary},
                     {"application/zip", binary},
                     {"multipart/form-data", parts}};
  return {{"summary", "Add a bag: one scan file (?format=), a zip of DICOM or DICOS files, or those files as "
                      "multipart/form-data; loaded once, a scan that does not load is kept as rejected. A scanner's "
                      "Threat Detection Report that comes with the scan becomes the bag's alarms; one sent alone "
                      "attaches to its scan's bag or waits for it (202)"},
          {"parameters",
           json::array({queryDescription("format", {{"type", "string"}},
                                         "upload format of one file: nrrd, vdb, openvdb, vti, mha, nii, nii.gz, dicos, "
                                         "dicom, zip (application/zip is zip; multipart/form-data needs none)"),
                        queryDescription("scanner", {{"type", "string"}}, "the scanner's name"),
                        queryDescription("flight", {{"type", "string"}}, "the flight"),
                        queryDescription("scanTime", {{"type", "string"}}, "time of the scan, UTC ISO 8601 or ms")})},
          {"requestBody", {{"required", true}, {"content", content}}},
          {"responses",
           {{"201", jsonOk("The bag, queued at level 1", ref("Bag"))},
            {"202", jsonOk("Threat Detection Reports without their scan: attached to its bag, or waiting for it",
                           {{"type", "object"},
                            {"properties", {{"reports", {{"type", "array"}, {"items", {{"type", "object"}}}}}}}})},
            {"400", errorResponse("The scan does not load (kept as a rejected bag), a refused archive or multipart "
                                  "body (invalid_upload: names, sizes, entries), or bad metadata")},
            {"409", errorResponse("duplicate_bag: a byte-identical scan is a bag already (the message names it)")},
            {"413", errorResponse("Body too large")},
            {"415", errorResponse("Another content type, or an unknown format (the message lists those taken)")},
            {"503", errorResponse("Too many reports wait for their scans, or the server is shutting down")}}}};
}

json alarmSchema() {
  const json vec3{{"type", "array"}, {"items", {{"type", "number"}}}, {"minItems", 3}, {"maxItems", 3}};
  return {{"type", "object"},
          {"properties",
           {{"id", {{"type", "integer"}}},
            {"pto", {{"type", "integer"}}},
            {"report", {{"type", "string"}}},
            {"category", {{"type", "string"}}},
            {"description", {{"type", "string"}}},
            {"probability", {{"type", "number"}, {"nullable", true}}},
            {"boxMinMm", vec3},
            {"boxMaxMm", vec3},
            {"answer",
             {{"type", "object"},
              {"nullable", true},
              {"properties",
               {{"answer", enumSchema(protocol::kAlarmAnswerNames)},
                {"user", {{"type", "string"}}},
                {"level", {{"type", "integer"}}},
                {"timeMs", {{"type", "integer"}}}}}}}}}};
}

json describeGetBagAlarms() {
  return {{"summary", "A bag's scanner reports and their alarms (threat objects) with the latest answer to each; for "
                      "the screener holding the bag and supervisors"},
          {"parameters", bagIdParameter()},
          {"responses",
           {{"200", jsonOk("Reports and alarms",
                           {{"type", "object"},
                            {"properties",
                             {{"bag", {{"type", "integer"}}},
                              {"reports", {{"type", "array"}, {"items", {{"type", "object"}}}}},
                              {"alarms", {{"type", "array"}, {"items", alarmSchema()}}},
                              {"open", {{"type", "integer"}}}}}})},
            {"403", errorResponse("Not the screener holding the bag, nor a supervisor")},
            {"404", errorResponse("Unknown bag")}}}};
}

json describePostBagAlarm() {
  json responses{{"200", jsonOk("The alarm with its answer, and how many stay open",
                                {{"type", "object"},
                                 {"properties",
                                  {{"bag", {{"type", "integer"}}}, {"alarm", alarmSchema()}, {"open", {{"type", "integer"}}}}}})},
                 {"400", errorResponse("Bad body")},
                 {"404", errorResponse("Unknown bag or alarm")}};
  responses.update(kScreeningErrors);
  return {{"summary", "Confirm or reject one of the scanner's alarms on the bag the caller holds (recorded in the "
                      "audit trail); a decision needs every alarm answered"},
          {"parameters", bagIdParameter()},
          {"requestBody",
           jsonBody({{"type", "object"},
                     {"required", {"leaseToken", "alarm", "answer"}},
                     {"properties",
                      {{"leaseToken", leaseTokenSchema()},
                       {"alarm", {{"type", "integer"}, {"minimum", 1}, {"maximum", protocol::kMaxAlarmsPerBag}}},
                       {"answer", enumSchema(protocol::kAlarmAnswerNames)}}}})},
          {"responses", responses}};
}

json describeGetBagTdr() {
  json parameters = bagIdParameter();
  parameters.push_back(queryDescription("type", {{"type", "string"}, {"enum", json::array({"operator", "machine"})}},
                                        "operator (default): the final decision; machine: the server's own alarms "
                                        "(TDR Type MACHINE)"));
  return {{"summary", "The final decision on a DICOS bag as an operator Threat Detection Report, or (type=machine) "
                      "the server's machine alarms on a bag as a MACHINE one (DICOS TDR; docs/tip.md lists every "
                      "attribute written)"},
          {"parameters", parameters},
          {"responses",
           {{"200", {{"description", "The report"},
                     {"content", {{"application/dicom", {{"schema", {{"type", "string"}, {"format", "binary"}}}}}}}}},
            {"404", errorResponse("Unknown bag")},
            {"400", errorResponse("type is neither operator nor machine")},
            {"409", errorResponse("The bag has no final verdict yet (not_decided), or its scan is not DICOS (not_dicos); "
                                  "type=machine: no machine report was recorded (no_machine_report)")}}}};
}

json describeGetBags() {
  return {{"summary", "Queue summary: counts per level, and a page of bags"},
          {"parameters",
           json::array({queryDescription("status", enumSchema(protocol::kBagStatusNames), "only bags of this status"),
                        queryDescription("after", {{"type", "integer"}}, "page on after this bag id"),
                        queryDescription("limit",
                                         {{"type", "integer"}, {"minimum", 1}, {"maximum", protocol::kMaxPageLimit}},
                                         "bags a page")})},
          {"responses",
           {{"200", jsonOk("Queues and bags",
                           {{"type", "object"},
                            {"properties",
                             {{"queues", ref("QueueCounts")},
                              {"bags", {{"type", "array"}, {"items", ref("Bag")}}},
                              {"nextAfter", {{"type", "integer"}, {"nullable", true}}}}}})},
            {"400", errorResponse("Bad filter")}}}};
}

json describeNextBag() {
  json responses{{"200", jsonOk("The bag with its volume id and lease, or bag null when the queue is empty",
                                {{"type", "object"},
                                 {"properties",
                                  {{"bag", ref("Bag")},
                                   {"volume", {{"type", "string"}}},
                                   {"lease",
                                    {{"type", "object"},
                                     {"properties", {{"token", {{"type", "string"}}}, {"expiresMs", {{"type", "integer"}}}}}}},
                                   {"resumed", {{"type", "boolean"}}},
                                   {"queues", ref("QueueCounts")}}}})},
                 {"400", errorResponse("Bad body")}};
  responses.update(kScreeningErrors);
  responses["403"] =
      errorResponse("not_permitted: the role may not screen the level, or the caller decided the named bag at level 1");
  responses["404"] = errorResponse("unknown_bag: no bag with the bagId asked for");
  responses["409"] = errorResponse("The bag named by bagId cannot be had: already_decided, bag_rejected, bag_unavailable "
                                   "(someone else holds it, or it waits at another level), already_holding (the caller "
                                   "holds another bag); or the lease is lost or expired");
  return {{"summary", "Take the next bag of a level (or the one the caller holds), or at level 2 the bag named by bagId: "
                      "a lease for --lease-s"},
          {"requestBody",
           {{"required", false},
            {"content",
             {{"application/json",
               {{"schema",
                 {{"type", "object"},
                  {"properties",
                   {{"level", {{"type", "integer"}, {"enum", {1, 2}}}},
                    {"bagId",
                     {{"type", "integer"},
                      {"minimum", 1},
                      {"maximum", 9007199254740991},
                      {"description", "the bag wanted, at level 2 only (with level 2): that bag or a refusal, never "
                                      "another; level-1 bags go out in queue order"}}}}}}}}}}}}},
          {"responses", responses}};
}

json describeGetBag() {
  return {{"summary", "A bag's history: the bag, its decisions with marks, its audit records"},
          {"parameters", bagIdParameter()},
          {"responses",
           {{"200", jsonOk("History",
                           {{"type", "object"},
                            {"properties",
                             {{"bag", ref("Bag")},
                              {"decisions", {{"type", "array"}, {"items", ref("Decision")}}},
                              {"audit", {{"type", "array"}, {"items", ref("AuditRecord")}}},
                              {"auditTruncated", {{"type", "boolean"}}}}}})},
            {"404", errorResponse("Unknown bag")}}}};
}

json describeBagReplay() {
  json parameters = bagIdParameter();
  parameters.push_back(queryDescription("user", {{"type", "string"}}, "only this screener's frames"));
  return {{"summary", "The still frames the audit trail recorded for a bag, to render again (replay)"},
          {"parameters", parameters},
          {"responses",
           {{"200", jsonOk("Still frames",
                           {{"type", "object"},
                            {"properties",
                             {{"bag", {{"type", "integer"}}},
                              {"volume", {{"type", "string"}}},
                              {"frames", {{"type", "array"}, {"items", {{"type", "object"}}}}},
                              {"truncated", {{"type", "boolean"}}}}}})},
            {"404", errorResponse("Unknown bag")}}}};
}

json describeBagReplayFrame() {
  json parameters = bagIdParameter();
  parameters.push_back(json{{"name", "seq"}, {"in", "query"}, {"required", true},
                            {"schema", {{"type", "integer"}, {"minimum", 1}}},
                            {"description", "the frame.still record"}});
  return {{"summary", "A recorded still frame rendered again; X-Pixels-Match says whether its pixels hash as recorded"},
          {"parameters", parameters},
          {"responses",
           {{"200", {{"description", "The frame (X-Recorded-Sha256, X-Replayed-Sha256, X-Pixels-Match)"},
                     {"content", {{"image/png", {{"schema", {{"type", "string"}, {"format", "binary"}}}}}}}}},
            {"400", errorResponse("No seq")},
            {"404", errorResponse("Unknown bag, or no still frame record with that seq on it")},
            {"409", errorResponse("The bag's scan no longer loads")},
            {"503", errorResponse("Busy, or the render passed its deadline")},
            {"507", errorResponse("No memory left for the bag's volume")}}}};
}

json describeDecision() {
  json responses{{"200", jsonOk("The decision and the bag after it; on a bag with a projected threat, its score "
                                "instead (tip, rescreen: the bag stays the caller's, its lease renewed to leaseExpiresMs)",
                                {{"type", "object"},
                                 {"properties",
                                  {{"decision", ref("Decision")},
                                   {"bag", ref("Bag")},
                                   {"tip", ref("ThreatResult")},
                                   {"rescreen", {{"type", "boolean"}}},
                                   {"leaseExpiresMs", {{"type", "integer"}}}}}})},
                 {"400", errorResponse("Bad verdict or marks")},
                 {"404", errorResponse("Unknown bag")}};
  responses.update(kScreeningErrors);
  return {{"summary", "Decide the bag the caller holds: clear, or suspect with 1 to " +
                          std::to_string(protocol::kMaxMarksPerDecision) + " marks"},
          {"parameters", bagIdParameter()},
          {"requestBody", jsonBody(ref("DecisionRequest"))},
          {"responses", responses}};
}

json describeLease() {
  json responses{{"200", jsonOk("The new expiry",
                                {{"type", "object"},
                                 {"properties", {{"bag", {{"type", "integer"}}}, {"expiresMs", {{"type", "integer"}}}}}})},
                 {"400", errorResponse("Bad body")},
                 {"404", errorResponse("Unknown bag")}};
  responses.update(kScreeningErrors);
  return {{"summary", "Renew the caller's lease on the bag by --lease-s"},
          {"parameters", bagIdParameter()},
          {"requestBody",
           jsonBody({{"type", "object"},
                     {"required", {"leaseToken"}},
                     {"properties", {{"leaseToken", leaseTokenSchema()}}}})},
          {"responses", responses}};
}

json describeAudit() {
  return {{"summary", "The audit trail, filtered by bag, user and time [from, to), by increasing seq"},
          {"parameters",
           json::array({queryDescription("bag", {{"type", "integer"}}, "only records of this bag"),
                        queryDescription("user", {{"type", "string"}}, "only records of this user"),
                        queryDescription("from", {{"type", "string"}}, "at or after this UTC time (ISO 8601 or ms)"),
                        queryDescription("to", {{"type", "string"}}, "before this UTC time"),
                        queryDescription("after", {{"type", "integer"}}, "page on after this seq"),
                        queryDescription("limit",
                                         {{"type", "integer"}, {"minimum", 1}, {"maximum", protocol::kMaxPageLimit}},
                                         "records a page")})},
          {"responses",
           {{"200", jsonOk("Records",
                           {{"type", "object"},
                            {"properties",
                             {{"records", {{"type", "array"}, {"items", ref("AuditRecord")}}},
                              {"nextAfter", {{"type", "integer"}, {"nullable", true}}}}}})},
            {"400", errorResponse("Bad filter")}}}};
}

json describeAuditHead() {
  return {{"summary", "The audit chain's head as stored now, to publish, and what the verification at start found"},
          {"responses",
           {{"200", jsonOk("The head",
                           {{"type", "object"},
                            {"properties",
                             {{"seq", {{"type", "integer"}}},
                              {"hash", {{"type", "string"}}},
                              {"timeMs", {{"type", "integer"}, {"nullable", true}}},
                              {"time", {{"type", "string"}, {"nullable", true}}},
                              {"atStart",
                               {{"type", "object"},
                                {"properties",
                                 {{"verified", {{"type", "boolean"}}},
                                  {"readOnly", {{"type", "boolean"}}},
                                  {"reason", {{"type", "string"}}},
                                  {"records", {{"type", "integer"}}},
                                  {"headSeq", {{"type", "integer"}}},
                                  {"headHash", {{"type", "string"}}},
                                  {"seconds", {{"type", "number"}}}}}}}}}})},
            {"503", errorResponse("The store cannot be reached")}}}};
}

json describeScreeners() {
  return {{"summary", "Supervisor view: who holds which bag, decisions and figures per screener in [from, to)"},
          {"parameters",
           json::array({queryDescription("from", {{"type", "string"}}, "default: a day before to"),
                        queryDescription("to", {{"type", "string"}}, "default: now")})},
          {"responses",
           {{"200", jsonOk("Screeners",
                           {{"type", "object"},
                            {"properties",
                             {{"holdings", {{"type", "array"}, {"items", {{"type", "object"}}}}},
                              {"figures", {{"type", "array"}, {"items", {{"type", "object"}}}}},
                              {"decisions", {{"type", "array"}, {"items", ref("Decision")}}},
                              {"queues", ref("QueueCounts")},
                              {"fromMs", {{"type", "integer"}}},
                              {"toMs", {{"type", "integer"}}}}}})},
            {"400", errorResponse("Bad time")}}}};
}

json describeStats() {
  return {{"summary", "Screener performance in [from, to): bags per hour, time per bag, TIP hits, false alarms"},
          {"parameters",
           json::array({queryDescription("from", {{"type", "string"}}, "default: a day before to"),
                        queryDescription("to", {{"type", "string"}}, "default: now"),
                        queryDescription("format", {{"type", "string"}, {"enum", {"json", "csv"}}},
                                         "csv: one line per screener (default json)")})},
          {"responses",
           {{"200",
             {{"description", "Figures per screener"},
              {"content",
               {{"application/json",
                 {{"schema",
                   {{"type", "object"},
                    {"properties",
                     {{"screeners", {{"type", "array"}, {"items", {{"type", "object"}}}}},
                      {"truncated", {{"type", "boolean"}}},
                      {"fromMs", {{"type", "integer"}}},
                      {"toMs", {{"type", "integer"}}}}}}}}},
                {"text/csv", {{"schema", {{"type", "string"}}}}}}}}},
            {"400", errorResponse("Bad time or format")}}}};
}

using session::Role;
using session::roleBit;
constexpr session::RoleSet kAny = session::kAnyRole;
constexpr session::RoleSet kAdmin = roleBit(Role::kAdmin);
constexpr session::RoleSet kOperators = roleBit(Role::kSupervisor) | roleBit(Role::kAutomation) | roleBit(Role::kAdmin);
// Who screens bags, who supervises, who adds them (session/screening_service.h maps these to the store's roles).
constexpr session::RoleSet kScreening = roleBit(Role::kScreener) | roleBit(Role::kSupervisor) | roleBit(Role::kAdmin);
constexpr session::RoleSet kSupervising = roleBit(Role::kSupervisor) | roleBit(Role::kAdmin);
constexpr session::RoleSet kIntake = roleBit(Role::kAutomation) | roleBit(Role::kSupervisor) | roleBit(Role::kAdmin);

}  // namespace

const std::vector<Route>& apiRoutes() {
  // method, path, heavy, open, roles, handler, description
  static const std::vector<Route> routes{
      {"GET", "/api/v1/health", false, true, kAny, getHealth, describeHealth},
      {"POST", "/api/v1/login", false, true, kAny, postLogin, describeLogin},
      {"POST", "/api/v1/logout", false, true, kAny, postLogout, describeLogout},
      {"GET", "/api/v1/whoami", false, false, kAny, getWhoami, describeWhoami},
      {"GET", "/api/v1/tokens", false, false, kSupervising, getTokens, describeTokens},
      {"POST", "/api/v1/tokens", true, false, kSupervising, postTokens, describeAddToken},
      {"DELETE", "/api/v1/tokens/{id}", true, false, kSupervising, deleteToken, describeRevokeToken},
      {"GET", "/api/v1/volumes", false, false, kAny, getVolumes, describeVolumes},
      {"POST", "/api/v1/volumes", true, false, kAdmin, postVolumes, describeLoadVolume},
      {"GET", "/api/v1/volumes/{id}", false, false, kAny, getVolume, describeVolume},
      {"DELETE", "/api/v1/volumes/{id}", true, false, kAdmin, deleteVolume, describeDeleteVolume},
      {"POST", "/api/v1/render", true, false, kAny, postRender, describeRender},
      {"POST", "/api/v1/pick", true, false, kAny, postPick, describePick},
      {"GET", "/api/v1/metrics", false, false, kOperators, getMetrics, describeMetrics},
      {"GET", "/api/v1/openapi.json", false, true, kAny, getOpenApi, describeOpenApi},
      {"GET", "/api/v1/session", false, false, kAny, getSession, describeSession},
      {"POST", "/api/v1/bags", true, false, kIntake, postBags, describePostBags},
      {"GET", "/api/v1/bags", false, false, kAny, getBags, describeGetBags},
      {"POST", "/api/v1/bags/next", true, false, kScreening, postBagsNext, describeNextBag},
      {"GET", "/api/v1/bags/{id}", false, false, kSupervising, getBag, describeGetBag},
      {"GET", "/api/v1/bags/{id}/replay", false, false, kSupervising, getBagReplay, describeBagReplay},
      {"GET", "/api/v1/bags/{id}/replay/frame", true, false, kSupervising, getBagReplayFrame, describeBagReplayFrame},
      {"POST", "/api/v1/bags/{id}/decision", false, false, kScreening, postDecision, describeDecision},
      {"POST", "/api/v1/bags/{id}/lease", false, false, kScreening, postLease, describeLease},
      {"GET", "/api/v1/bags/{id}/alarms", false, false, kScreening, getBagAlarms, describeGetBagAlarms},
      {"POST", "/api/v1/bags/{id}/alarms", false, false, kScreening, postBagAlarm, describePostBagAlarm},
      {"GET", "/api/v1/bags/{id}/tdr", true, false, kSupervising, getBagTdr, describeGetBagTdr},
      {"GET", "/api/v1/audit", false, false, kSupervising, getAudit, describeAudit},
      {"GET", "/api/v1/audit/head", false, false, kSupervising, getAuditHead, describeAuditHead},
      {"GET", "/api/v1/screeners", false, false, kSupervising, getScreeners, describeScreeners},
      {"GET", "/api/v1/stats", false, false, kSupervising, getStats, describeStats},
  };
  return routes;
}

}  // namespace unveil::server
