// The candidate tour through a real server on loopback: a screener takes a packed bag with a projected threat over a
// WebSocket, lists its candidates, opens the lens on the threat's, skips one and marks it (bag.candidate), decides
// with the mark the server gave and hits; the audit trail keeps candidate.shown, .skipped and .marked in order, the
// statistics count the candidates shown and the threat found through the tour. Refused: a scan without calibration,
// indexes out of range, hostile values, an outcome without a held bag. The tour runs on SQLite and PostgreSQL.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "protocol/screening_messages.h"
#include "protocol/session_messages.h"
#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "server/server.h"
#include "server_test_util.h"
#include "session/bag_candidates.h"
#include "session/screening_service.h"
#include "test_client.h"
#include "tests/screening/temp_postgres.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::as;
using testing::Headers;
using testing::httpRequest;

// A suitcase in the packer's scale, marked as packed (so its materials are known): a fabric floor and a ceramic
// screen standing across it, with room for a projected threat.
std::string packedBagNrrd() {
  constexpr int kSize = 112;
  constexpr float kSpacingMm = 2.5f;
  Volume v(VoxelType::kUint16, {kSize, kSize, kSize}, Vec3f{kSpacingMm, kSpacingMm, kSpacingMm});
  BagWriter w(v);
  const float e = static_cast<float>(kSize) * kSpacingMm;
  paintShell(w, {2, 2, 2}, {e - 2, e - 2, e - 2}, 3.f, DemoMaterials::kPlastic);
  paintBox(w, {5, 5, 5}, {e - 5, e - 5, 0.25f * e}, DemoMaterials::kFabric);
  paintBox(w, {5, 0.35f * e, 0.25f * e}, {e - 5, 0.35f * e + 10, 0.8f * e}, DemoMaterials::kCeramic);
  std::string text = "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 112 112 112\nspacings: 2.5 2.5 2.5\n"
                     "encoding: raw\nendian: little\nunveil_pack_description:=a tour bag\n\n";
  const auto bytes = v.bytes();
  text.append(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  return text;
}

// The next text message answering command `id` (frames and other replies skipped).
std::optional<json> replyTo(testing::WsClient& client, std::uint64_t id, std::chrono::milliseconds timeout = 30s) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now());
    const auto message = client.next(left);
    if (!message) return std::nullopt;
    if (message->binary) continue;
    const json j = message->json();
    if (j.contains("id") && j["id"] == id) return j;
  }
  return std::nullopt;
}

bool nextStill(testing::WsClient& client) {
  for (int i = 0; i < 200; ++i) {
    const auto frame = client.nextFrame(20s);
    if (!frame) return false;
    if (frame->header().flags & protocol::FrameHeader::kStill) return true;
  }
  return false;
}

std::string errorCode(const std::optional<json>& reply) {
  if (!reply) return "no reply";
  if ((*reply)["type"] != "error") return "no error: " + reply->dump();
  return (*reply)["error"]["code"];
}

class CandidateTourServer : public ::testing::Test {
 protected:
  CandidateTourServer() : dir_("candidate-tour") {}
  // A server with TIP on every level-1 bag, on that store (SQLite in the test's folder by default).
  void start(const std::string& storeSpec = {}) {
    ServerConfig c = testing::screeningServerConfig(dir_.path() / "state", storeSpec);
    c.screening.tipRate = 1.0;
    c.screening.tipSeed = 5;
    // The tour, not the search's budget, is under test: a budget no machine reaches (commands wait twice it).
    c.candidates.search.budgetMs = 30'000.0;
    server_ = std::make_unique<Server>(std::move(c));
    server_->start();
  }
  session::ScreeningService& screening() { return *server_->screening(); }
  std::uint16_t port() const { return server_->port(); }
  json call(const std::string& method, const std::string& target, const Headers& who, const std::string& body = {},
            unsigned expected = 200, const std::string& type = "application/json") {
    const auto result = httpRequest(port(), method, target, body, type, who);
    EXPECT_EQ(result.status, expected) << method << " " << target << ": " << result.body;
    return result.body.empty() ? json() : json::parse(result.body);
  }
  // The bag's records, oldest first.
  std::vector<screening::AuditRecord> recordsOf(std::int64_t bag) {
    screening().flushAudit();
    screening::AuditFilter filter;
    filter.bagId = bag;
    filter.limit = screening::kMaxPageLimit;
    return screening().store().listAudit(filter);
  }

  // The tour of a TIP bag: listed, the threat's candidate shown, another skipped, the threat's marked, the decision
  // with the server's mark a hit; the trail and the figures after it.
  void tourAndHit();

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
};

void CandidateTourServer::tourAndHit() {
  const Headers sam = as("sam", "screener");
  const json bag = call("POST", "/api/v1/bags?format=nrrd", as("belt", "automation"), packedBagNrrd(), 201,
                        "application/octet-stream");
  const std::int64_t bagId = bag["id"];
  testing::WsClient::Options options;
  options.headers = sam;
  testing::WsClient client(port(), options);
  client.send(R"({"type": "bag.next", "id": 1})");
  const auto taken = replyTo(client, 1);
  ASSERT_TRUE(taken && (*taken)["type"] == "bag") << (taken ? taken->dump() : "no reply");
  ASSERT_EQ(screening().activeTips(), 1u) << "a threat was projected";
  json projected;
  for (const auto& r : recordsOf(bagId)) {
    if (r.action == "tip.projected") projected = json::parse(r.payload);
  }
  ASSERT_TRUE(projected.is_object());
  const std::string volume = (*taken)["volume"];
  client.send(json{{"type", "open"}, {"id", 2}, {"volume", volume}, {"width", 64}, {"height", 48}}.dump());
  ASSERT_TRUE(nextStill(client));

  client.send(R"({"type": "lens.candidates", "id": 3})");
  const auto list = replyTo(client, 3);
  ASSERT_TRUE(list && (*list)["type"] == "candidates") << (list ? list->dump() : "no reply");
  EXPECT_EQ(protocol::validateReply(*list, protocol::ProtocolLimits{}), "candidates");
  EXPECT_EQ((*list)["volumeId"], volume);
  const json& candidates = (*list)["candidates"];
  ASSERT_GE(candidates.size(), 2u) << "the threat and the screen: " << list->dump();
  // The threat's candidate: the one whose anchor lies within the threat's sphere, nearest its centre.
  const Vec3f threatMm{projected["centerMm"][0].get<float>(), projected["centerMm"][1].get<float>(),
                       projected["centerMm"][2].get<float>()};
  const float threatRadiusMm = projected["radiusMm"].get<float>();
  int threat = 0;
  float nearestMm = threatRadiusMm;
  for (const json& c : candidates) {
    const Vec3f anchor{c["anchorMm"][0].get<float>(), c["anchorMm"][1].get<float>(), c["anchorMm"][2].get<float>()};
    if (length(anchor - threatMm) <= nearestMm) {
      nearestMm = length(anchor - threatMm);
      threat = c["index"];
    }
  }
  ASSERT_GT(threat, 0) << projected["threat"] << " is no candidate: " << list->dump();
  const int other = threat == 1 ? 2 : 1;
  const int count = static_cast<int>(candidates.size());

  client.send(json{{"type", "lens.candidate"}, {"id", 4}, {"index", threat}}.dump());
  const auto shown = replyTo(client, 4);
  ASSERT_TRUE(shown && (*shown)["type"] == "candidate") << (shown ? shown->dump() : "no reply");
  EXPECT_EQ(protocol::validateReply(*shown, protocol::ProtocolLimits{}), "candidate");
  EXPECT_EQ((*shown)["candidate"], candidates[threat - 1]);
  EXPECT_EQ((*shown)["lens"]["target"], candidates[threat - 1]["anchorMm"]);
  ASSERT_TRUE(nextStill(client));

  // Refused, each naming the field, and the session goes on.
  client.send(json{{"type", "lens.candidate"}, {"id", 5}, {"index", count + 1}}.dump());
  const auto beyond = replyTo(client, 5);
  EXPECT_EQ(errorCode(beyond), "invalid_field");
  client.send(R"({"type": "lens.candidate", "id": 6, "index": 0})");
  EXPECT_EQ(errorCode(replyTo(client, 6)), "out_of_range");
  client.send(R"({"type": "lens.candidate", "id": 7, "index": 18446744073709551615})");
  EXPECT_EQ(errorCode(replyTo(client, 7)), "out_of_range");
  client.send(R"({"type": "lens.candidate", "id": 16, "index": 1e308})");
  EXPECT_EQ(errorCode(replyTo(client, 16)), "wrong_type");
  client.send(R"({"type": "lens.candidate", "id": 8, "index": "next\u0000"})");
  EXPECT_EQ(errorCode(replyTo(client, 8)), "invalid_field");
  client.send(R"({"type": "lens.candidate", "id": 9, "index": {"$gt": 1}})");
  EXPECT_EQ(errorCode(replyTo(client, 9)), "wrong_type");
  client.send(R"({"type": "bag.candidate", "id": 10, "index": 1, "outcome": "marked", "mark": {}})");
  EXPECT_EQ(errorCode(replyTo(client, 10)), "unknown_field");
  client.send(R"({"type": "bag.candidate", "id": 11, "index": -3, "outcome": "skipped"})");
  EXPECT_EQ(errorCode(replyTo(client, 11)), "out_of_range");
  client.send(json{{"type", "bag.candidate"}, {"id", 12}, {"index", count + 1}, {"outcome", "skipped"}}.dump());
  const auto noSuch = replyTo(client, 12);
  EXPECT_EQ(errorCode(noSuch), "invalid_field");
  if (noSuch && noSuch->contains("error")) {
    EXPECT_EQ((*noSuch)["error"]["field"], "index");
  }

  client.send(json{{"type", "bag.candidate"}, {"id", 13}, {"index", other}, {"outcome", "skipped"}}.dump());
  const auto skipped = replyTo(client, 13);
  ASSERT_TRUE(skipped && (*skipped)["type"] == "candidateOutcome") << (skipped ? skipped->dump() : "no reply");
  EXPECT_FALSE(skipped->contains("mark"));
  client.send(json{{"type", "bag.candidate"}, {"id", 14}, {"index", threat}, {"outcome", "marked"}}.dump());
  const auto marked = replyTo(client, 14);
  ASSERT_TRUE(marked && (*marked)["type"] == "candidateOutcome") << (marked ? marked->dump() : "no reply");
  const protocol::CandidateOutcomeReply outcome = protocol::parseCandidateOutcomeReply(*marked);
  EXPECT_EQ(outcome.bag, bagId);
  ASSERT_TRUE(outcome.mark.has_value());
  EXPECT_EQ((*marked)["mark"]["pointMm"], candidates[threat - 1]["anchorMm"]);
  EXPECT_NE(outcome.mark->note.value_or("").find("candidate " + std::to_string(threat)), std::string::npos);

  // The decision carries the server's mark as the client adds it: a hit, found through the tour.
  client.send(json{{"type", "bag.decide"}, {"id", 15}, {"verdict", "suspect"}, {"marks", {(*marked)["mark"]}}}.dump());
  const auto scored = replyTo(client, 15);
  ASSERT_TRUE(scored && scored->contains("tip")) << (scored ? scored->dump() : "no reply");
  EXPECT_EQ((*scored)["tip"]["hit"], true) << scored->dump();

  std::vector<std::string> tour;
  json shownRecord, markedRecord;
  for (const auto& r : recordsOf(bagId)) {
    if (!r.action.starts_with("candidate.") && r.action != "tip.scored") continue;
    tour.push_back(r.action);
    EXPECT_EQ(r.user, "sam");
    if (r.action == "candidate.shown") shownRecord = json::parse(r.payload);
    if (r.action == "candidate.marked") markedRecord = json::parse(r.payload);
  }
  EXPECT_EQ(tour, (std::vector<std::string>{"candidate.shown", "candidate.skipped", "candidate.marked", "tip.scored"}));
  EXPECT_EQ(shownRecord["index"], threat);
  EXPECT_EQ(shownRecord["class"], candidates[threat - 1]["class"]);
  EXPECT_NEAR(shownRecord["score"].get<double>(), candidates[threat - 1]["score"].get<double>(), 1e-6);
  EXPECT_EQ(markedRecord["anchorMm"], candidates[threat - 1]["anchorMm"]);
  EXPECT_TRUE(screening().store().verifyAudit().ok);

  const json stats = call("GET", "/api/v1/stats", as("ada", "supervisor"));
  ASSERT_EQ(stats["screeners"].size(), 1u) << stats.dump();
  EXPECT_EQ(stats["screeners"][0]["candidatesShown"], 1);
  EXPECT_EQ(stats["screeners"][0]["tipHits"], 1);
  EXPECT_EQ(stats["screeners"][0]["threatFoundThroughTour"], 1);
  const auto csv = httpRequest(port(), "GET", "/api/v1/stats?format=csv", "", "", as("ada", "supervisor"));
  EXPECT_NE(csv.body.find(",candidatesShown,threatFoundThroughTour,"), std::string::npos) << csv.body;
}

TEST_F(CandidateTourServer, AScreenerToursMarksAndHitsAProjectedThreatAndTheTrailAndFiguresSaySo) {
  start();
  tourAndHit();
}

// The same on PostgreSQL: the trail and the figures read from its store.
TEST_F(CandidateTourServer, TheTourIsRecordedAndCountedOnPostgres) {
  std::unique_ptr<unveil::testing::TempPostgres> postgres;
  std::string spec;
  try {
    postgres = std::make_unique<unveil::testing::TempPostgres>();
    spec = postgres->createDatabase("candidate_tour");
  } catch (const std::exception& e) {
    GTEST_FAIL() << "this test needs a PostgreSQL server: " << e.what();
  }
  start(spec);
  tourAndHit();
  server_.reset();
}

// A scan whose file carries no calibration (and no --material-scale) has no candidates, and the error says how to
// give it some; bag.candidate without a held bag is refused before anything is looked up.
TEST_F(CandidateTourServer, AScanWithoutCalibrationAndAnOutcomeWithoutABagAreRefused) {
  start();
  const Headers ada = as("ada", "admin");
  const json loaded = call("POST", "/api/v1/volumes?format=nrrd&id=ramp", ada, testing::makeNrrdBytes(16), 201,
                           "application/octet-stream");
  EXPECT_EQ(loaded["id"], "ramp");
  testing::WsClient::Options options;
  options.headers = ada;
  testing::WsClient client(port(), options);
  client.send(R"({"type": "lens.candidates", "id": 1})");
  EXPECT_EQ(errorCode(replyTo(client, 1)), "not_open");
  client.send(R"({"type": "open", "id": 2, "volume": "ramp", "width": 64, "height": 48})");
  ASSERT_TRUE(nextStill(client));
  client.send(R"({"type": "lens.candidates", "id": 3})");
  const auto refused = replyTo(client, 3);
  EXPECT_EQ(errorCode(refused), "no_calibration");
  if (refused && refused->contains("error")) {
    EXPECT_NE((*refused)["error"]["message"].get<std::string>().find("--material-scale"), std::string::npos)
        << refused->dump();
  }
  client.send(R"({"type": "lens.candidate", "id": 4, "index": "next"})");
  EXPECT_EQ(errorCode(replyTo(client, 4)), "no_calibration");
  client.send(R"({"type": "bag.candidate", "id": 5, "index": 1, "outcome": "marked"})");
  EXPECT_EQ(errorCode(replyTo(client, 5)), "lease_lost");
  // The session still serves.
  client.send(R"({"type": "camera", "id": 6, "orbit": [5, 0]})");
  EXPECT_TRUE(nextStill(client));
}

}  // namespace
}  // namespace unveil::server
