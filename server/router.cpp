// Route table, request validation (method, content type, body) and the mapping of errors to statuses.
#include "server/router.h"

#include <algorithm>
#include <cstdio>

#include "protocol/json_guard.h"
#include "protocol/rest_messages.h"
#include "protocol/session_messages.h"
#include "server/openapi.h"

namespace unveil::server {

namespace ec = protocol::error_code;
using nlohmann::json;

namespace {

const std::string kJson = "application/json";

std::vector<std::string_view> segments(std::string_view path) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  while (start < path.size()) {
    if (path[start] == '/') {
      ++start;
      continue;
    }
    const std::size_t end = std::min(path.find('/', start), path.size());
    out.push_back(path.substr(start, end - start));
    start = end;
  }
  return out;
}

// Matches "/api/v1/volumes/{id}" against a path; the {id} segment (percent-decoded) goes to `param`.
bool matches(std::string_view pattern, std::string_view path, std::string& param) {
  const auto want = segments(pattern);
  const auto have = segments(path);
  if (want.size() != have.size() || (path.size() > 1 && path.back() == '/')) return false;
  for (std::size_t i = 0; i < want.size(); ++i) {
    if (want[i].front() == '{') {
      if (!percentDecode(have[i], param) || param.empty()) return false;
    } else if (want[i] != have[i]) {
      return false;
    }
  }
  return true;
}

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
  if (mediaType(request) != kJson) {
    throw ApiError(415, ec::kUnsupportedMediaType, "the body must be application/json");
  }
}

unsigned statusFor(const protocol::ProtocolError& e) {
  if (e.code() == ec::kTooLarge) return 413;
  if (e.code() == ec::kUnknownVolume) return 404;
  return 400;
}

std::string formatMs(double ms) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3f", ms);
  return text;
}

}  // namespace

const std::vector<RouteSpec>& apiRoutes() {
  static const std::vector<RouteSpec> routes{
      {"GET", "/api/v1/health", false},      {"GET", "/api/v1/volumes", false},
      {"POST", "/api/v1/volumes", true},     {"GET", "/api/v1/volumes/{id}", false},
      {"DELETE", "/api/v1/volumes/{id}", true}, {"POST", "/api/v1/render", true},
      {"POST", "/api/v1/pick", true},        {"GET", "/api/v1/metrics", false},
      {"GET", "/api/v1/openapi.json", false}, {"GET", "/api/v1/session", false},
  };
  return routes;
}

std::optional<std::string> queryParameter(std::string_view query, std::string_view name) {
  std::size_t start = 0;
  while (start <= query.size()) {
    const std::size_t end = std::min(query.find('&', start), query.size());
    const std::string_view pair = query.substr(start, end - start);
    const std::size_t eq = pair.find('=');
    const std::string_view key = pair.substr(0, eq);
    if (key == name) {
      std::string value;
      if (!percentDecode(eq == std::string_view::npos ? std::string_view() : pair.substr(eq + 1), value)) return {};
      return value;
    }
    start = end + 1;
  }
  return std::nullopt;
}

HttpResponse jsonResponse(unsigned status, const json& body, unsigned version, bool keepAlive) {
  HttpResponse res{static_cast<http::status>(status), version};
  res.set(http::field::content_type, kJson);
  res.set(http::field::cache_control, "no-store");
  res.keep_alive(keepAlive);
  res.body() = body.dump(-1, ' ', false, json::error_handler_t::replace);
  res.prepare_payload();
  return res;
}

HttpResponse errorResponse(unsigned status, const protocol::ProtocolError& error, unsigned version, bool keepAlive) {
  return jsonResponse(status, protocol::toJson(error), version, keepAlive);
}

HttpResponse errorResponse(unsigned status, std::string_view code, const std::string& message, unsigned version,
                           bool keepAlive) {
  return errorResponse(status, protocol::ProtocolError(code, message), version, keepAlive);
}

bool Router::isHeavy(const HttpRequest& request) {
  const std::string_view target(request.target().data(), request.target().size());
  const std::string_view path = target.substr(0, target.find('?'));
  const std::string method(request.method_string());
  std::string param;
  for (const RouteSpec& route : apiRoutes()) {
    if (route.method == method && matches(route.path, path, param)) return route.heavy;
  }
  return false;
}

HttpResponse Router::handle(const HttpRequest& request) const {
  const std::string_view target(request.target().data(), request.target().size());
  const std::size_t queryAt = target.find('?');
  const std::string_view path = target.substr(0, queryAt);
  const std::string_view query = queryAt == std::string_view::npos ? std::string_view() : target.substr(queryAt + 1);
  const bool keepAlive = request.keep_alive();
  try {
    if (path == kApiPrefix || path.starts_with(std::string(kApiPrefix) + "/")) return handleApi(request, path, query);
    return handleStatic(request);
  } catch (const ApiError& e) {
    HttpResponse res = errorResponse(static_cast<unsigned>(e.status()), e.error(), request.version(), keepAlive);
    if (e.status() == 503) res.set(http::field::retry_after, "1");
    return res;
  } catch (const protocol::ProtocolError& e) {
    return errorResponse(statusFor(e), e, request.version(), keepAlive);
  } catch (const std::exception& e) {
    return errorResponse(500, ec::kInternal, std::string("internal error: ") + e.what(), request.version(), keepAlive);
  }
}

HttpResponse Router::handleApi(const HttpRequest& request, std::string_view path, std::string_view query) const {
  const std::string method(request.method_string());
  const unsigned version = request.version();
  const bool keepAlive = request.keep_alive();
  std::string param;
  const RouteSpec* route = nullptr;
  std::string allowed;
  for (const RouteSpec& candidate : apiRoutes()) {
    if (!matches(candidate.path, path, param)) continue;
    allowed += (allowed.empty() ? "" : ", ") + std::string(candidate.method);
    if (candidate.method == method) route = &candidate;
  }
  if (allowed.empty()) {
    throw ApiError(404, ec::kNotFound, "no route " + protocol::quoteForMessage(path));
  }
  if (route == nullptr) {
    HttpResponse res = errorResponse(405, ec::kMethodNotAllowed,
                                     method + " is not allowed on " + std::string(path) + "; allowed: " + allowed,
                                     version, keepAlive);
    res.set(http::field::allow, allowed);
    return res;
  }
  matches(route->path, path, param);
  const protocol::ProtocolLimits& limits = services_.limits().protocol;
  const std::string_view routePath = route->path;

  if (routePath == "/api/v1/health") return jsonResponse(200, services_.health(), version, keepAlive);
  if (routePath == "/api/v1/openapi.json") return jsonResponse(200, openApiDocument(), version, keepAlive);
  if (routePath == "/api/v1/metrics") {
    HttpResponse res{http::status::ok, version};
    res.set(http::field::content_type, "text/plain; version=0.0.4; charset=utf-8");
    res.keep_alive(keepAlive);
    res.body() = services_.metricsText();
    res.prepare_payload();
    return res;
  }
  if (routePath == "/api/v1/session") {
    HttpResponse res = errorResponse(426, ec::kInvalidField,
                                     "this is the WebSocket session endpoint; send an Upgrade: websocket request",
                                     version, keepAlive);
    res.set(http::field::upgrade, "websocket");
    return res;
  }
  if (routePath == "/api/v1/volumes") {
    if (method == "GET") return jsonResponse(200, services_.listVolumes(), version, keepAlive);
    const std::string type = mediaType(request);
    if (type == kJson) {
      const auto body = protocol::parseVolumeLoadRequest(protocol::parseJsonLimited(request.body(), limits), limits);
      return jsonResponse(201, services_.loadVolume(body), version, keepAlive);
    }
    if (type != "application/octet-stream") {
      throw ApiError(415, ec::kUnsupportedMediaType,
                     "POST /api/v1/volumes takes application/json ({\"path\": ...}) or application/octet-stream "
                     "(the file, with ?format=)");
    }
    const auto format = queryParameter(query, "format");
    if (!format || format->empty()) throw ApiError(400, ec::kMissingField, "an upload needs ?format=", "format");
    const auto id = queryParameter(query, "id");
    if (id && !protocol::isValidVolumeId(*id)) {
      throw ApiError(400, ec::kInvalidField, "id must be 1 to 64 of A-Z a-z 0-9 . _ - (not starting with '.')", "id");
    }
    return jsonResponse(201, services_.uploadVolume(request.body(), *format, id), version, keepAlive);
  }
  if (routePath == "/api/v1/volumes/{id}") {
    if (method == "GET") return jsonResponse(200, services_.volumeDetails(param), version, keepAlive);
    services_.deleteVolume(param);
    HttpResponse res{http::status::no_content, version};
    res.keep_alive(keepAlive);
    return res;
  }
  if (routePath == "/api/v1/render") {
    requireJson(request);
    const auto body = protocol::parseRenderRequest(protocol::parseJsonLimited(request.body(), limits), limits);
    const EncodedImage image = services_.render(body);
    HttpResponse res{http::status::ok, version};
    res.set(http::field::content_type, std::string(protocol::imageFormatContentType(body.format)));
    res.set(http::field::cache_control, "no-store");
    res.set("X-Render-Ms", formatMs(image.stats.renderMs));
    res.set("X-Encode-Ms", formatMs(image.encodeMs));
    res.keep_alive(keepAlive);
    res.body().assign(image.bytes.begin(), image.bytes.end());
    res.prepare_payload();
    return res;
  }
  if (routePath == "/api/v1/pick") {
    requireJson(request);
    const auto body = protocol::parsePickRequest(protocol::parseJsonLimited(request.body(), limits), limits);
    return jsonResponse(200, services_.pick(body), version, keepAlive);
  }
  throw ApiError(500, ec::kInternal, "route without a handler: " + std::string(routePath));
}

HttpResponse Router::handleStatic(const HttpRequest& request) const {
  const unsigned version = request.version();
  const bool keepAlive = request.keep_alive();
  if (request.method() != http::verb::get && request.method() != http::verb::head) {
    HttpResponse res = errorResponse(405, ec::kMethodNotAllowed, "static files take GET and HEAD", version, keepAlive);
    res.set(http::field::allow, "GET, HEAD");
    return res;
  }
  StaticFiles::File file;
  const std::string_view target(request.target().data(), request.target().size());
  switch (files_.lookup(target, file)) {
    case StaticFiles::Result::kForbidden:
      return errorResponse(403, ec::kForbidden, "path outside the web directory", version, keepAlive);
    case StaticFiles::Result::kNotFound:
      return errorResponse(404, ec::kNotFound, "no file " + protocol::quoteForMessage(target), version, keepAlive);
    case StaticFiles::Result::kFound:
      break;
  }
  HttpResponse res{http::status::ok, version};
  res.set(http::field::content_type, file.contentType);
  res.set("X-Content-Type-Options", "nosniff");
  res.keep_alive(keepAlive);
  const std::size_t size = file.body.size();
  if (request.method() != http::verb::head) res.body() = std::move(file.body);
  res.prepare_payload();
  // A HEAD answer carries the length the GET body would have.
  if (request.method() == http::verb::head) res.content_length(size);
  return res;
}

}  // namespace unveil::server
