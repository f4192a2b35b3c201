// The OpenAPI document and the router agree: every route is documented, and every documented operation is routed.
#include "server/openapi.h"

#include <gtest/gtest.h>

#include <set>

#include "render/demo/demo_bag.h"
#include "server/router.h"
#include "server/server.h"
#include "session/services.h"
#include "server_test_util.h"

namespace unveil::server {
namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

TEST(OpenApi, IsOpenApi3) {
  const auto& doc = openApiDocument();
  EXPECT_TRUE(doc["openapi"].get<std::string>().starts_with("3."));
  EXPECT_TRUE(doc.contains("info"));
  EXPECT_TRUE(doc["components"]["schemas"].contains("Error"));
}

TEST(OpenApi, ListsEveryRoute) {
  const auto& paths = openApiDocument()["paths"];
  for (const Route& route : apiRoutes()) {
    const std::string path(route.path);
    ASSERT_TRUE(paths.contains(path)) << path;
    EXPECT_TRUE(paths[path].contains(lower(route.method))) << route.method << " " << path;
  }
}

TEST(OpenApi, EveryDocumentedOperationIsRouted) {
  std::set<std::pair<std::string, std::string>> routed;
  for (const Route& route : apiRoutes()) routed.insert({lower(route.method), std::string(route.path)});
  testing::TempDir web("openapi-web");
  session::RenderService render(session::makeBackends({.backend = "cpu", .cpuThreads = 1}));
  session::VolumeRegistry volumes;
  session::Metrics metrics;
  session::SessionHub hub(4);
  session::Services services(ServerLimits{}, {}, volumes, render, metrics, hub);
  const StaticFiles files(web.path());
  AccessGuard access(AccessConfig{}, false);
  const Router router(services, files, access);
  const Caller caller{session::anonymousIdentity(), "127.0.0.1", {}};
  for (const auto& [path, operations] : openApiDocument()["paths"].items()) {
    for (const auto& [method, operation] : operations.items()) {
      EXPECT_TRUE(routed.count({method, path})) << method << " " << path;
      // The router answers it from its API table: neither "no route" nor "method not allowed".
      std::string target = path;
      if (const auto at = target.find("{id}"); at != std::string::npos) target.replace(at, 4, "no-such-volume");
      HttpRequest req{http::string_to_verb(std::string(method == "get" ? "GET" : method == "post" ? "POST" : "DELETE")),
                      target, 11};
      const HttpResponse res = router.handle(req, caller);
      EXPECT_NE(res.result_int(), 405) << method << " " << path;
      if (res.result_int() == 404) {
        EXPECT_EQ(nlohmann::json::parse(res.body())["error"]["code"], "unknown_volume") << method << " " << path;
      }
      EXPECT_TRUE(operation.contains("responses")) << method << " " << path;
    }
  }
}

TEST(OpenApi, ServedByTheRouter) {
  testing::TempDir web("openapi-served");
  session::RenderService render(session::makeBackends({.backend = "cpu", .cpuThreads = 1}));
  session::VolumeRegistry volumes;
  session::Metrics metrics;
  session::SessionHub hub(4);
  session::Services services(ServerLimits{}, {}, volumes, render, metrics, hub);
  const StaticFiles files(web.path());
  AccessGuard access(AccessConfig{}, false);
  const Router router(services, files, access);
  const Caller caller{session::anonymousIdentity(), "127.0.0.1", {}};
  const HttpResponse res = router.handle(HttpRequest{http::verb::get, "/api/v1/openapi.json", 11}, caller);
  ASSERT_EQ(res.result_int(), 200);
  EXPECT_EQ(nlohmann::json::parse(res.body()), openApiDocument());
}

}  // namespace
}  // namespace unveil::server
