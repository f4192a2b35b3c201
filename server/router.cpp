// Matching a request against the route table, the static files, and the mapping of errors to statuses.
#include "server/router.h"

#include <algorithm>
#include <cstdio>

#include "protocol/json_guard.h"
#include "protocol/session_messages.h"

namespace unveil::server {

namespace ec = protocol::error_code;
using nlohmann::json;
using session::ApiError;

namespace {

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

unsigned statusFor(const protocol::ProtocolError& e) {
  if (e.code() == ec::kTooLarge) return 413;
  if (e.code() == ec::kUnknownVolume) return 404;
  return 400;
}

}  // namespace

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
  res.set(http::field::content_type, std::string(kJsonContentType));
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
  for (const Route& route : apiRoutes()) {
    if (route.method == method && matches(route.path, path, param)) return route.heavy;
  }
  return false;
}

HttpResponse Router::handle(const HttpRequest& request, const Caller& caller) const {
  const std::string_view target(request.target().data(), request.target().size());
  const std::size_t queryAt = target.find('?');
  const std::string_view path = target.substr(0, queryAt);
  const std::string_view query = queryAt == std::string_view::npos ? std::string_view() : target.substr(queryAt + 1);
  const bool keepAlive = request.keep_alive();
  try {
    if (path == kApiPrefix || path.starts_with(std::string(kApiPrefix) + "/")) return handleApi(request, path, query, caller);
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

namespace {

// The API route a request is for, with its {id} parameter, or the answer when there is none or the caller may not
// call it (the one place that decides both, for the header and for the whole request).
struct RouteAdmission {
  const Route* route = nullptr;
  std::string param;
  std::optional<HttpResponse> refusal;
};

RouteAdmission admitToRoute(const HttpRequest& request, std::string_view path, const Caller& caller) {
  RouteAdmission out;
  const std::string method(request.method_string());
  std::string allowed;
  for (const Route& candidate : apiRoutes()) {
    if (!matches(candidate.path, path, out.param)) continue;
    allowed += (allowed.empty() ? "" : ", ") + std::string(candidate.method);
    if (candidate.method == method) out.route = &candidate;
  }
  const auto refuse = [&](unsigned status, std::string_view code, const std::string& message) {
    out.route = nullptr;
    out.refusal = errorResponse(status, code, message, request.version(), request.keep_alive());
    return out;
  };
  if (allowed.empty()) return refuse(404, ec::kNotFound, "no route " + protocol::quoteForMessage(path));
  if (out.route == nullptr) {
    refuse(405, ec::kMethodNotAllowed, method + " is not allowed on " + std::string(path) + "; allowed: " + allowed);
    out.refusal->set(http::field::allow, allowed);
    return out;
  }
  matches(out.route->path, path, out.param);
  if (out.route->open) return out;
  if (!caller.identity) {
    refuse(401, ec::kUnauthenticated, "sign in first: a Bearer token, the login cookie, or the proxy's user header");
    out.refusal->set(http::field::www_authenticate, "Bearer realm=\"unveil\"");
    return out;
  }
  if ((out.route->roles & session::roleBit(caller.identity->role)) == 0) {
    const std::string routePath(out.route->path);
    return refuse(403, ec::kForbidden,
                  std::string(session::roleName(caller.identity->role)) + " " + caller.identity->user + " may not " +
                      method + " " + routePath);
  }
  return out;
}

}  // namespace

std::optional<HttpResponse> Router::refuseBeforeBody(const HttpRequest& header, const Caller& caller) {
  const std::string_view target(header.target().data(), header.target().size());
  const std::string_view path = target.substr(0, target.find('?'));
  if (path == kApiPrefix || path.starts_with(std::string(kApiPrefix) + "/")) {
    return admitToRoute(header, path, caller).refusal;
  }
  if (header.method() != http::verb::get && header.method() != http::verb::head) {
    HttpResponse res = errorResponse(405, ec::kMethodNotAllowed, "static files take GET and HEAD", header.version(),
                                     header.keep_alive());
    res.set(http::field::allow, "GET, HEAD");
    return res;
  }
  return std::nullopt;
}

HttpResponse Router::handleApi(const HttpRequest& request, std::string_view path, std::string_view query,
                               const Caller& caller) const {
  RouteAdmission admitted = admitToRoute(request, path, caller);
  if (admitted.refusal) return std::move(*admitted.refusal);
  return admitted.route->handle(RouteCall{request, query, admitted.param, caller, services_, access_, screening_});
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
