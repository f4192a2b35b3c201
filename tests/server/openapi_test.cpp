// The OpenAPI document and the router agree: every route is documented, and every documented operation is routed;
// the screening schemas state the bounds and words that protocol/ defines and its parsers check.
#include "server/openapi.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "protocol/errors.h"
#include "protocol/screening_messages.h"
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

template <std::size_t N>
std::vector<std::string> words(const std::array<std::string_view, N>& names) {
  return std::vector<std::string>(names.begin(), names.end());
}

const nlohmann::json& schema(const char* name) { return openApiDocument()["components"]["schemas"][name]; }

// A REST decision of `marks` marks, each with `note` and `label`, at `coordinateMm` on every axis.
nlohmann::json decision(std::size_t marks, const std::string& label, const std::string& note, double coordinateMm,
                        const std::string& token = "5b1c0e6f2a9d43e8b7c1d0a4f3e2b1c0") {
  nlohmann::json list = nlohmann::json::array();
  for (std::size_t i = 0; i < marks; ++i) {
    list.push_back({{"pointMm", {coordinateMm, -coordinateMm, 0}}, {"label", label}, {"note", note}});
  }
  return {{"leaseToken", token}, {"verdict", "suspect"}, {"marks", list}};
}

bool parses(const nlohmann::json& body) {
  try {
    (void)protocol::parseDecisionRequest(body, true);
    return true;
  } catch (const protocol::ProtocolError&) {
    return false;
  }
}

// The document reads the same definitions as the parsers: each bound it states is protocol's constant, and the
// parser takes a body at the bound and refuses one past it, so that neither side drifts alone.
TEST(OpenApi, ScreeningSchemasStateTheProtocolBounds) {
  const auto& mark = schema("Mark")["properties"];
  const auto& request = schema("DecisionRequest")["properties"];
  const std::size_t maxMarks = request["marks"]["maxItems"].get<std::size_t>();
  const std::size_t maxNote = mark["note"]["maxLength"].get<std::size_t>();
  const double maxMm = mark["pointMm"]["items"]["maximum"].get<double>();
  const std::size_t maxToken = request["leaseToken"]["maxLength"].get<std::size_t>();
  EXPECT_EQ(maxMarks, protocol::kMaxMarksPerDecision);
  EXPECT_EQ(maxNote, protocol::kMaxMarkNoteBytes);
  EXPECT_EQ(maxMm, protocol::kMaxMarkCoordinateMm);
  EXPECT_EQ(mark["pointMm"]["items"]["minimum"].get<double>(), -protocol::kMaxMarkCoordinateMm);
  EXPECT_EQ(maxToken, protocol::kMaxLeaseTokenBytes);
  EXPECT_EQ(request["leaseToken"]["minLength"], 1);

  const std::string label = mark["label"]["enum"][0].get<std::string>();
  EXPECT_TRUE(parses(decision(maxMarks, label, std::string(maxNote, 'n'), maxMm, std::string(maxToken, 'a'))));
  EXPECT_FALSE(parses(decision(maxMarks + 1, label, "", 1)));
  EXPECT_FALSE(parses(decision(1, label, std::string(maxNote + 1, 'n'), 1)));
  EXPECT_FALSE(parses(decision(1, label, "", std::nextafter(maxMm, 2 * maxMm))));
  EXPECT_FALSE(parses(decision(1, label, "", 1, std::string(maxToken + 1, 'a'))));
  EXPECT_FALSE(parses(decision(1, label, "", 1, "")));

  // The lease route's body takes the same token.
  const auto& lease = openApiDocument()["paths"]["/api/v1/bags/{id}/lease"]["post"]["requestBody"]["content"]
                                       ["application/json"]["schema"]["properties"]["leaseToken"];
  EXPECT_EQ(lease, request["leaseToken"]);
  EXPECT_NO_THROW(protocol::parseLeaseRenewalRequest({{"leaseToken", std::string(maxToken, 'a')}}));
  EXPECT_THROW(protocol::parseLeaseRenewalRequest({{"leaseToken", std::string(maxToken + 1, 'a')}}),
               protocol::ProtocolError);
}

TEST(OpenApi, ScreeningEnumerationsAreTheProtocolWords) {
  const auto& mark = schema("Mark")["properties"];
  EXPECT_EQ(mark["label"]["enum"].get<std::vector<std::string>>(), words(protocol::kMarkLabelNames));
  const auto verdicts = words(protocol::kVerdictNames);
  EXPECT_EQ(schema("DecisionRequest")["properties"]["verdict"]["enum"].get<std::vector<std::string>>(), verdicts);
  EXPECT_EQ(schema("Decision")["properties"]["verdict"]["enum"].get<std::vector<std::string>>(), verdicts);
  EXPECT_EQ(schema("Bag")["properties"]["finalVerdict"]["enum"].get<std::vector<std::string>>(), verdicts);
  EXPECT_EQ(schema("Bag")["properties"]["source"]["enum"].get<std::vector<std::string>>(),
            words(protocol::kBagSourceNames));
  const auto statuses = words(protocol::kBagStatusNames);
  EXPECT_EQ(schema("Bag")["properties"]["status"]["enum"].get<std::vector<std::string>>(), statuses);
  bool statusQuery = false;
  for (const auto& parameter : openApiDocument()["paths"]["/api/v1/bags"]["get"]["parameters"]) {
    if (parameter["name"] != "status") continue;
    statusQuery = true;
    EXPECT_EQ(parameter["schema"]["enum"].get<std::vector<std::string>>(), statuses);
  }
  EXPECT_TRUE(statusQuery);

  // Every label and verdict the document lists is one the parser takes, and a word it does not list is refused.
  for (const auto& label : mark["label"]["enum"]) {
    EXPECT_TRUE(parses(decision(1, label.get<std::string>(), "", 1))) << label;
  }
  EXPECT_FALSE(parses(decision(1, "kniife", "", 1)));
  for (const auto& verdict : verdicts) {
    nlohmann::json body{{"leaseToken", "t"}, {"verdict", verdict}};
    if (verdict == "suspect") body["marks"] = decision(1, "gun", "", 1)["marks"];
    EXPECT_NO_THROW(protocol::parseDecisionRequest(body, true)) << verdict;
  }
  EXPECT_THROW(protocol::parseDecisionRequest({{"leaseToken", "t"}, {"verdict", "maybe"}}, true),
               protocol::ProtocolError);
}

}  // namespace
}  // namespace unveil::server
