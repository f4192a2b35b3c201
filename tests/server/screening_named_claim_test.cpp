// A named level-2 bag taken through a real server: bag.next and POST /api/v1/bags/next with bagId, hostile ids
// refused naming the field, bags that cannot be had refused with the store's codes, and the claim's record.
#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "screening/screening_store.h"
#include "server/server.h"
#include "server_test_util.h"
#include "session/screening_service.h"
#include "test_client.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::as;
using testing::Headers;
using testing::httpRequest;

class NamedClaimTest : public ::testing::Test {
 protected:
  NamedClaimTest() : dir_("screening-named-claim") {
    ServerConfig c = testing::smallServerConfig();
    c.demoSize = 0;
    c.backends.backend = "cpu";
    c.access.mode = AuthMode::kProxy;
    c.access.trustedProxies = {parseNetwork("127.0.0.0/8")};
    c.screening.storeSpec = "sqlite:" + (dir_.path() / "state" / "screening.db").string();
    c.screening.uploadDir = dir_.path() / "state" / "bags";
    c.screening.inboxPoll = std::chrono::hours(1);
    c.screening.sweepInterval = std::chrono::hours(1);
    server_ = std::make_unique<Server>(std::move(c));
    server_->start();
  }
  session::ScreeningService& screening() { return *server_->screening(); }
  json call(const std::string& method, const std::string& target, const Headers& who, const std::string& body = {},
            unsigned expected = 200, const std::string& type = "application/json") {
    const auto result = httpRequest(server_->port(), method, target, body, type, who);
    EXPECT_EQ(result.status, expected) << method << " " << target << ": " << result.body;
    return result.body.empty() ? json() : json::parse(result.body);
  }
  // A new bag of its own bytes (`side` voxels a side), queued at level 1.
  std::int64_t upload(int side) {
    return call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(side), 201,
                "application/octet-stream")["id"];
  }
  // The caller renders the bag's volume once over REST: a bag is decided only by someone it was shown to.
  void look(const std::string& volume, const Headers& who) {
    const json body{{"volume", volume}, {"width", 32}, {"height", 24}, {"camera", {{"eye", {4, -40, 4}}, {"center", {4, 4, 4}}}}};
    const auto shown = httpRequest(server_->port(), "POST", "/api/v1/render", body.dump(), "application/json", who);
    EXPECT_EQ(shown.status, 200u) << "render of " << volume << ": " << shown.body;
  }
  // The level-1 screener takes the next bag over REST, looks at it and sends it to level 2.
  std::int64_t suspectAtLevel1(const Headers& who) {
    const json next = call("POST", "/api/v1/bags/next", who);
    const std::int64_t id = next["bag"]["id"];
    look(next["volume"], who);
    const json decision{{"leaseToken", next["lease"]["token"]},
                        {"verdict", "suspect"},
                        {"marks", json::array({{{"pointMm", {4, 4, 4}}, {"label", "knife"}}})}};
    EXPECT_EQ(call("POST", "/api/v1/bags/" + std::to_string(id) + "/decision", who, decision.dump())["bag"]["level"], 2);
    return id;
  }

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
};

// The error a session answers command `id` with.
json errorOf(testing::WsClient& client, std::uint64_t id) {
  for (;;) {
    const auto error = client.nextOfType("error", 10s);
    if (!error) return json();
    if ((*error)["id"] == id) return (*error)["error"];
  }
}

TEST_F(NamedClaimTest, ASupervisorGetsTheBagNamedOrARefusalSayingWhy) {
  const Headers sam = as("sam", "screener");
  const std::int64_t oldest = (upload(8), suspectAtLevel1(sam));
  const std::int64_t held = (upload(10), suspectAtLevel1(sam));
  const std::int64_t wanted = (upload(12), suspectAtLevel1(sam));
  const std::int64_t level1 = upload(14);
  EXPECT_LT(oldest, wanted);

  // Another supervisor takes one of them by its id over REST.
  const json toms = call("POST", "/api/v1/bags/next", as("tom", "supervisor"),
                         json{{"level", 2}, {"bagId", held}}.dump());
  ASSERT_EQ(toms["bag"]["id"], held);
  EXPECT_EQ(toms["bag"]["holder"]["user"], "tom");

  testing::WsClient::Options options;
  options.headers = as("pat", "supervisor");
  testing::WsClient client(server_->port(), options);
  struct Hostile {
    std::string fields;
    std::string code;
  };
  const Hostile hostile[] = {
      {R"("level": 2, "bagId": 0)", "out_of_range"},
      {R"("level": 2, "bagId": -3)", "out_of_range"},
      {R"("level": 2, "bagId": 9007199254740992)", "out_of_range"},
      {R"("level": 2, "bagId": 18446744073709551615)", "out_of_range"},
      {R"("level": 2, "bagId": 1e300)", "wrong_type"},
      {R"("level": 2, "bagId": 2.5)", "wrong_type"},
      {R"("level": 2, "bagId": ")" + std::to_string(wanted) + "\"", "wrong_type"},
      {R"("level": 2, "bagId": [1])", "wrong_type"},
      {R"("bagId": )" + std::to_string(wanted), "invalid_field"},  // level 1 goes in queue order
      {R"("level": 1, "bagId": )" + std::to_string(level1), "invalid_field"},
  };
  std::uint64_t id = 100;
  for (const Hostile& h : hostile) {
    client.send(R"({"type": "bag.next", "id": )" + std::to_string(++id) + ", " + h.fields + "}");
    const json error = errorOf(client, id);
    EXPECT_EQ(error["code"], h.code) << h.fields << ": " << error.dump();
    EXPECT_EQ(error["field"], "bagId") << h.fields << ": " << error.dump();
  }

  // Bags that exist but cannot be had: 409 with the store's code, the message saying why.
  const auto refused = [&](std::int64_t bagId, const std::string& code, const std::string& says) {
    client.send(json{{"type", "bag.next"}, {"id", ++id}, {"level", 2}, {"bagId", bagId}}.dump());
    const json error = errorOf(client, id);
    EXPECT_EQ(error["code"], code) << error.dump();
    EXPECT_NE(error.value("message", "").find(says), std::string::npos) << error.dump();
  };
  refused(held, "bag_unavailable", "held by tom");
  refused(level1, "bag_unavailable", "waits at level 1");
  refused(9'000'000'000'000, "unknown_bag", "no bag");

  // The bag named, not the oldest waiting one.
  client.send(json{{"type", "bag.next"}, {"id", ++id}, {"level", 2}, {"bagId", wanted}}.dump());
  const auto taken = client.nextOfType("bag", 20s);
  ASSERT_TRUE(taken);
  EXPECT_EQ((*taken)["id"], id);
  ASSERT_EQ((*taken)["bag"]["id"], wanted);
  EXPECT_EQ((*taken)["bag"]["level"], 2);
  EXPECT_EQ((*taken)["volume"], "bag-" + std::to_string(wanted));
  // Holding it, the supervisor gets no other bag by its id; the oldest still waits for the queue.
  refused(oldest, "already_holding", "you hold bag " + std::to_string(wanted));
  EXPECT_EQ(screening().store().getBag(oldest)->status, screening::BagStatus::kQueued);

  // The claim's record says it was asked for by id.
  screening::AuditFilter filter;
  filter.bagId = wanted;
  filter.actionPrefix = "bag.assigned";
  const auto records = screening().store().listAudit(filter);
  ASSERT_EQ(records.size(), 2u);  // sam's at level 1, pat's at level 2
  EXPECT_FALSE(json::parse(records[0].payload).contains("byId"));
  EXPECT_EQ(records[1].user, "pat");
  EXPECT_EQ(json::parse(records[1].payload)["byId"], true);

  // Over REST the same rules: a string id is refused naming it, a decided bag with its code.
  const json wrong = call("POST", "/api/v1/bags/next", as("tom", "supervisor"),
                          R"({"level": 2, "bagId": "7"})", 400);
  EXPECT_EQ(wrong["error"]["code"], "wrong_type");
  EXPECT_EQ(wrong["error"]["field"], "bagId");
  const json tomsAgain = call("POST", "/api/v1/bags/next", as("tom", "supervisor"), json{{"level", 2}}.dump());
  ASSERT_EQ(tomsAgain["bag"]["id"], held);
  EXPECT_TRUE(tomsAgain["resumed"]);
  look(tomsAgain["volume"], as("tom", "supervisor"));
  call("POST", "/api/v1/bags/" + std::to_string(held) + "/decision", as("tom", "supervisor"),
       json{{"leaseToken", toms["lease"]["token"]}, {"verdict", "clear"}}.dump());
  const json decided = call("POST", "/api/v1/bags/next", as("lee", "supervisor"),
                            json{{"level", 2}, {"bagId", held}}.dump(), 409);
  EXPECT_EQ(decided["error"]["code"], "already_decided");
}

}  // namespace
}  // namespace unveil::server
