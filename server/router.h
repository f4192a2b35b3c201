// REST routing as a pure function: a request in, a response out, through the ApiServices interface. No sockets.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "protocol/errors.h"
#include "server/access_guard.h"
#include "server/http_types.h"
#include "server/static_files.h"
#include "session/access.h"
#include "session/api_services.h"

namespace unveil::session {
class ScreeningService;
}  // namespace unveil::session

namespace unveil::server {

inline constexpr std::string_view kApiPrefix = "/api/v1";
inline constexpr std::string_view kSessionPath = "/api/v1/session";
inline constexpr std::string_view kLoginPath = "/api/v1/login";
inline constexpr std::string_view kJsonContentType = "application/json";

// What a route's handler is given: the request, its query string, the {id} segment of the path (percent-decoded;
// empty for routes without one), who is calling, the services behind the API and the access guard (for logins).
struct RouteCall {
  const HttpRequest& request;
  std::string_view query;
  const std::string& param;
  const Caller& caller;
  session::ApiServices& services;
  AccessGuard& access;
  // Null when the server runs without a screening store: the screening routes answer 404.
  session::ScreeningService* screening;
};

// One REST route. The table of them (apiRoutes) is the only list of routes: the router dispatches from it and the
// OpenAPI document is generated from it, so a route cannot be served undocumented or documented unserved.
struct Route {
  std::string_view method;  // "GET", "POST", "DELETE"
  std::string_view path;    // OpenAPI form: "/api/v1/volumes/{id}"
  bool heavy;               // may render, pick or load: run off the I/O threads
  bool open;                // answered without signing in
  session::RoleSet roles;   // otherwise: the roles that may call it (others get 403, callers not signed in 401)
  HttpResponse (*handle)(const RouteCall& call);
  nlohmann::json (*describe)();  // the OpenAPI operation object (summary, parameters, body, responses)
};

// Every route, in the order of PROTOCOL.md section 4.
const std::vector<Route>& apiRoutes();

class Router {
 public:
  Router(session::ApiServices& services, const StaticFiles& files, AccessGuard& access,
         session::ScreeningService* screening = nullptr)
      : services_(services), files_(files), access_(access), screening_(screening) {}

  // The answer to a request from `caller`, whose identity the access guard established.
  HttpResponse handle(const HttpRequest& request, const Caller& caller) const;
  // Whether handling may take long; the transport runs such requests on a separate pool.
  static bool isHeavy(const HttpRequest& request);
  // The answer to a request that no body can change, from its header alone: 401 for a caller not signed in on a
  // route that needs it, 403 for a role the route does not take, 404 and 405 for no route. Nullopt when the route
  // takes this caller (or the request is for a static file): then the body is worth reading.
  static std::optional<HttpResponse> refuseBeforeBody(const HttpRequest& header, const Caller& caller);

 private:
  HttpResponse handleApi(const HttpRequest& request, std::string_view path, std::string_view query,
                         const Caller& caller) const;
  HttpResponse handleStatic(const HttpRequest& request) const;

  session::ApiServices& services_;
  const StaticFiles& files_;
  AccessGuard& access_;
  session::ScreeningService* screening_;
};

// The protocol's error body with the given status; used by the transport too (413, 431, 503 before routing).
HttpResponse errorResponse(unsigned status, const protocol::ProtocolError& error, unsigned version, bool keepAlive);
HttpResponse errorResponse(unsigned status, std::string_view code, const std::string& message, unsigned version,
                           bool keepAlive);
HttpResponse jsonResponse(unsigned status, const nlohmann::json& body, unsigned version, bool keepAlive);

// Value of ?name= in a query string, percent-decoded; empty optional when absent.
std::optional<std::string> queryParameter(std::string_view query, std::string_view name);

}  // namespace unveil::server
