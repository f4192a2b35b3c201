// Screening through a real server on loopback with a real SQLite store (and PostgreSQL for the concurrent
// screeners): intake from an inbox folder, the REST flow with roles, and 32 screeners taking bags at once.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "render/frame.h"
#include "render/volume/skip_grid.h"
#include "screening/audit_chain.h"
#include "server/server.h"
#include "server_test_util.h"
#include "session/screening_service.h"
#include "session/services.h"
#include "session/view_conversion.h"
#include "test_client.h"
#include "tests/screening/temp_postgres.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::as;
using testing::Headers;
namespace fs = std::filesystem;

// A NRRD header that promises more bytes than the file holds: the loader refuses it.
const std::string kBrokenNrrd = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 64 64 64\nencoding: raw\n\nshort";

// A bag in the packer's scale as NRRD bytes, marked as packed so that TIP knows its materials (or not: an
// operator's own scan, whose values TIP knows only through --material-scale): a suitcase with a fabric floor and a
// ceramic screen standing across it. A `copy` other than 0 gives other bytes (a key of its own), so that the queue
// does not take a second bag for the first one again.
std::string packedBagNrrd(int size, float spacingMm, bool markedPacked = true, int copy = 0) {
  Volume v(VoxelType::kUint16, {size, size, size}, Vec3f{spacingMm, spacingMm, spacingMm});
  BagWriter w(v);
  const float e = static_cast<float>(size) * spacingMm;
  paintShell(w, {2, 2, 2}, {e - 2, e - 2, e - 2}, 3.f, DemoMaterials::kPlastic);
  paintBox(w, {5, 5, 5}, {e - 5, e - 5, 0.25f * e}, DemoMaterials::kFabric);
  paintBox(w, {5, 0.35f * e, 0.25f * e}, {e - 5, 0.35f * e + 10, 0.8f * e}, DemoMaterials::kCeramic);
  const std::string side = std::to_string(size);
  const std::string spacing = std::to_string(spacingMm);
  std::string text = "NRRD0004\ntype: uint16\ndimension: 3\nsizes: " + side + " " + side + " " + side + "\nspacings: " +
                     spacing + " " + spacing + " " + spacing + "\nencoding: raw\nendian: little\n" +
                     (markedPacked ? "unveil_pack_description:=a test bag\n" : "") +
                     (copy != 0 ? "unveil_copy:=" + std::to_string(copy) + "\n" : std::string()) + "\n";
  const auto bytes = v.bytes();
  text.append(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  return text;
}

class ScreeningTest : public ::testing::Test {
 protected:
  ScreeningTest() : dir_("screening") {}

  ServerConfig config(const std::string& storeSpec = {}) {
    // The tests drive the inbox listings themselves (scanInbox), so the watcher thread only lists once at start.
    return testing::screeningServerConfig(dir_.path() / "state", storeSpec);
  }
  void start(ServerConfig c) {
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
  // The caller renders the bag's volume once over REST: a bag is decided only by someone it was shown to.
  void look(std::int64_t bagId, const Headers& who) {
    const json body{{"volume", "bag-" + std::to_string(bagId)},
                    {"width", 32},
                    {"height", 24},
                    {"camera", {{"eye", {4, -40, 4}}, {"center", {4, 4, 4}}}}};
    const auto shown = httpRequest(port(), "POST", "/api/v1/render", body.dump(), "application/json", who);
    EXPECT_EQ(shown.status, 200u) << "render of bag " << bagId << ": " << shown.body;
  }
  // The server's watcher lists the inbox once at start (its next listing is an hour away): the listings after this
  // returns are the test's own, until an upload, claim or decision wakes the watcher for a prefetch (which lists
  // the inbox again): a test that counts listings across one sets prefetchBags to 0.
  void watcherListed() {
    ASSERT_TRUE(testing::waitUntil([&] { return screening().inboxListings() >= 1; }, 10s));
  }

  std::int64_t countAudit(const std::string& action) {
    std::int64_t n = 0;
    screening::AuditFilter filter;
    filter.limit = screening::kMaxPageLimit;
    for (const auto& record : screening().store().listAudit(filter)) n += record.action == action ? 1 : 0;
    return n;
  }

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
};

TEST_F(ScreeningTest, InboxQueuesAGoodScanAndRejectsABrokenOneOnceWithTheLoadersReason) {
  const fs::path inbox = dir_.path() / "inbox";
  fs::create_directories(inbox);
  ServerConfig c = config();
  c.screening.inboxDir = inbox;
  start(c);
  watcherListed();
  testing::writeFile(inbox / "good.nrrd", testing::makeNrrdBytes(8));
  testing::writeFile(inbox / "broken.nrrd", kBrokenNrrd);
  testing::writeFile(inbox / ".partial.nrrd", testing::makeNrrdBytes(8));  // still being written under a dot name
  testing::writeFile(inbox / "notes.txt", "not a scan");
  // Only a file unchanged on the next listing has stopped growing: the first listing takes nothing.
  const std::uint64_t listings = screening().inboxListings();
  EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(screening().scanInbox(), 2);
  EXPECT_EQ(screening().inboxListings(), listings + 2);
  json summary;
  ASSERT_TRUE(testing::waitUntil(
      [&] {
        summary = call("GET", "/api/v1/bags", as("sam", "screener"));
        return summary["queues"]["level1"]["queued"] == 1 && summary["queues"]["rejected"] == 1;
      },
      10s))
      << summary.dump();
  const json rejected = call("GET", "/api/v1/bags?status=rejected", as("sam", "screener"));
  ASSERT_EQ(rejected["bags"].size(), 1u);
  EXPECT_EQ(rejected["bags"][0]["fileName"], "broken.nrrd");
  EXPECT_EQ(rejected["bags"][0]["source"], "inbox");
  const std::string reason = rejected["bags"][0]["rejectReason"];
  EXPECT_FALSE(reason.empty());
  // The loader's own words, not a generic refusal.
  EXPECT_NE(reason.find("bytes"), std::string::npos) << reason;

  // Never retried: later listings add nothing, and the trail holds one rejection.
  for (int i = 0; i < 5; ++i) EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(countAudit("bag.rejected"), 1);
  EXPECT_EQ(countAudit("bag.added"), 2);

  // A restarted server (same store) does not take the files again either.
  server_.reset();
  start(c);
  watcherListed();
  EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(countAudit("bag.added"), 2);

  // A file that keeps growing is not taken until it stops.
  testing::writeFile(inbox / "late.nrrd", testing::makeNrrdBytes(4));
  EXPECT_EQ(screening().scanInbox(), 0);
  testing::writeFile(inbox / "late.nrrd", testing::makeNrrdBytes(8));
  EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(screening().scanInbox(), 1);
  EXPECT_EQ(call("GET", "/api/v1/bags", as("sam", "screener"))["queues"]["level1"]["queued"], 2);
}

// A file name is bytes: one with a line break, one that is not UTF-8 and one past the bound on names become
// rejected bags under their escaped names, once (and not again after a restart), without their scans being read;
// a name of exactly the bound is a bag like any other.
TEST_F(ScreeningTest, InboxNamesThatCannotBeBagPathsAreRejectedOnceUnderTheirEscapedNames) {
  const fs::path inbox = dir_.path() / "inbox";
  fs::create_directories(inbox);
  const std::string longest(session::ScreeningSettings::kMaxInboxNameBytes - 5, 'b');
  const std::string tooLong(session::ScreeningSettings::kMaxInboxNameBytes - 4, 'c');
  testing::writeFile(inbox / "line\nbreak.nrrd", testing::makeNrrdBytes(8));
  testing::writeFile(inbox / "line\n2026-12-24 12:00:00.000 info forged.nrrd", testing::makeNrrdBytes(8));
  testing::writeFile(inbox / "latin1-\xE9t\xE9.nrrd", testing::makeNrrdBytes(8));
  testing::writeFile(inbox / (tooLong + ".nrrd"), testing::makeNrrdBytes(8));
  testing::writeFile(inbox / (longest + ".nrrd"), testing::makeNrrdBytes(8));
  ServerConfig c = config();
  c.screening.inboxDir = inbox;
  start(c);
  screening().scanInbox();
  screening().scanInbox();
  json rejected;
  ASSERT_TRUE(testing::waitUntil(
      [&] {
        rejected = call("GET", "/api/v1/bags?status=rejected", as("sue", "supervisor"));
        return rejected["bags"].size() == 4;
      },
      10s))
      << rejected.dump();
  std::map<std::string, std::string> reasons;
  for (const json& bag : rejected["bags"]) reasons[bag["fileName"]] = bag["rejectReason"];
  ASSERT_EQ(reasons.count("line\\nbreak.nrrd"), 1u) << rejected.dump();
  EXPECT_NE(reasons["line\\nbreak.nrrd"].find("line break"), std::string::npos) << reasons["line\\nbreak.nrrd"];
  EXPECT_EQ(reasons.count("line\\n2026-12-24 12:00:00.000 info forged.nrrd"), 1u) << rejected.dump();
  ASSERT_EQ(reasons.count("latin1-\\xe9t\\xe9.nrrd"), 1u) << rejected.dump();
  EXPECT_NE(reasons["latin1-\\xe9t\\xe9.nrrd"].find("not valid UTF-8"), std::string::npos);
  ASSERT_EQ(reasons.count(tooLong + ".nrrd"), 1u) << rejected.dump();
  EXPECT_NE(reasons[tooLong + ".nrrd"].find("201 bytes long"), std::string::npos) << reasons[tooLong + ".nrrd"];
  for (const auto& [name, reason] : reasons) {
    EXPECT_EQ(reason.find('\n'), std::string::npos) << reason;
    EXPECT_NE(reason.find("rename it"), std::string::npos) << reason;
  }
  const json queued = call("GET", "/api/v1/bags?status=queued", as("sue", "supervisor"));
  ASSERT_EQ(queued["bags"].size(), 1u) << queued.dump();
  EXPECT_EQ(queued["bags"][0]["fileName"], longest + ".nrrd");

  for (int i = 0; i < 5; ++i) EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(countAudit("bag.rejected"), 4);
  server_.reset();
  start(c);
  watcherListed();
  EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(screening().scanInbox(), 0);
  EXPECT_EQ(countAudit("bag.rejected"), 4);
  EXPECT_EQ(countAudit("bag.added"), 5);

  // Renamed, the scan is taken like any other.
  fs::rename(inbox / "line\nbreak.nrrd", inbox / "line-break.nrrd");
  screening().scanInbox();
  EXPECT_EQ(screening().scanInbox(), 1);
  EXPECT_EQ(call("GET", "/api/v1/bags", as("sue", "supervisor"))["queues"]["level1"]["queued"], 2);
}

TEST_F(ScreeningTest, RestFlowWithRoles) {
  start(config());
  const Headers scanner = as("scanner-3", "automation");
  const Headers sam = as("sam", "screener");
  const Headers sue = as("sue", "supervisor");

  // Intake: automation uploads; a screener may not.
  const json bag = call("POST", "/api/v1/bags?format=nrrd&scanner=CT-3&flight=LH123&scanTime=2026-12-14T09:30:00Z",
                        scanner, testing::makeNrrdBytes(16), 201, "application/octet-stream");
  const std::int64_t id = bag["id"];
  EXPECT_EQ(bag["status"], "queued");
  EXPECT_EQ(bag["metadata"]["scanner"], "CT-3");
  EXPECT_EQ(bag["metadata"]["flight"], "LH123");
  EXPECT_EQ(bag["metadata"]["scanTimeMs"], 1'797'240'600'000);
  call("POST", "/api/v1/bags?format=nrrd", sam, testing::makeNrrdBytes(8), 403, "application/octet-stream");
  const json broken = call("POST", "/api/v1/bags?format=nrrd", scanner, kBrokenNrrd, 400, "application/octet-stream");
  EXPECT_EQ(broken["error"]["code"], "invalid_volume");
  EXPECT_EQ(call("GET", "/api/v1/bags", sam)["queues"]["rejected"], 1);
  call("POST", "/api/v1/bags?format=exe", scanner, "MZ", 415, "application/octet-stream");
  call("POST", "/api/v1/bags?format=nrrd&scanTime=yesterday", scanner, testing::makeNrrdBytes(8), 400,
       "application/octet-stream");

  // Supervisors only: the audit trail, the screeners and a bag's history.
  const json refused = call("GET", "/api/v1/audit", sam, {}, 403);
  EXPECT_EQ(refused["error"]["code"], "forbidden");
  call("GET", "/api/v1/screeners", sam, {}, 403);
  call("GET", "/api/v1/bags/" + std::to_string(id), sam, {}, 403);
  call("POST", "/api/v1/bags/next", scanner, {}, 403);

  // The screener takes the bag: its volume is resident under the id the answer names.
  const json next = call("POST", "/api/v1/bags/next", sam);
  ASSERT_EQ(next["bag"]["id"], id);
  const std::string volume = next["volume"];
  const std::string token = next["lease"]["token"];
  EXPECT_EQ(next["bag"]["status"], "assigned");
  EXPECT_EQ(call("GET", "/api/v1/volumes/" + volume, sam)["dims"], json::array({16, 16, 16}));
  // Asking again hands back the same bag and lease.
  const json again = call("POST", "/api/v1/bags/next", sam);
  EXPECT_EQ(again["bag"]["id"], id);
  EXPECT_EQ(again["resumed"], true);
  const json holders = call("GET", "/api/v1/screeners", sue);
  ASSERT_EQ(holders["holdings"].size(), 1u);
  EXPECT_EQ(holders["holdings"][0]["user"], "sam");
  EXPECT_EQ(holders["holdings"][0]["bag"], id);

  // Hostile decisions: each refused with its reason, and nothing decided. Before sam has seen the bag, even a
  // good decision is refused.
  const std::string path = "/api/v1/bags/" + std::to_string(id) + "/decision";
  EXPECT_EQ(call("POST", path, sam, json{{"leaseToken", token}, {"verdict", "clear"}}.dump(), 409)["error"]["code"],
            "not_seen");
  look(id, sam);
  const auto reject = [&](const json& body, unsigned status, const std::string& code) {
    const json answer = call("POST", path, sam, body.dump(), status);
    EXPECT_EQ(answer["error"]["code"], code) << body.dump();
  };
  reject({{"leaseToken", token}, {"verdict", "suspect"}}, 400, "missing_field");
  reject({{"leaseToken", token}, {"verdict", "clear"}, {"marks", {{{"pointMm", {1, 2, 3}}}}}}, 400, "invalid_field");
  reject({{"leaseToken", token}, {"verdict", "suspect"}, {"marks", {{{"pointMm", {1, 2, 3}}, {"label", "bomb"}}}}}, 400,
         "invalid_field");
  reject({{"leaseToken", token}, {"verdict", "suspect"}, {"marks", {{{"pointMm", {1e9, 2, 3}}}}}}, 400, "out_of_range");
  reject({{"leaseToken", token}, {"verdict", "maybe"}}, 400, "invalid_field");
  reject({{"leaseToken", "0123456789abcdef0123456789abcdef"}, {"verdict", "clear"}}, 409, "lease_lost");
  json many = json::array();
  for (int i = 0; i < 33; ++i) many.push_back({{"pointMm", {i, 0, 0}}});
  reject({{"leaseToken", token}, {"verdict", "suspect"}, {"marks", many}}, 400, "out_of_range");
  call("POST", "/api/v1/bags/abc/decision", sam, json{{"leaseToken", token}, {"verdict", "clear"}}.dump(), 400);
  call("POST", "/api/v1/bags/999999/decision", sam, json{{"leaseToken", token}, {"verdict", "clear"}}.dump(), 404);

  // Suspect, with marks: the bag goes to level 2 and leaves memory.
  const json marks = json::array({{{"pointMm", {10.5, -20, 30}}, {"label", "knife"}, {"note", "blade by the laptop"}},
                                  {{"pointMm", {0, 0, 0}}}});
  const json decided = call("POST", path, sam, json{{"leaseToken", token}, {"verdict", "suspect"}, {"marks", marks}}.dump());
  EXPECT_EQ(decided["decision"]["verdict"], "suspect");
  EXPECT_EQ(decided["decision"]["user"], "sam");
  EXPECT_EQ(decided["decision"]["marks"].size(), 2u);
  EXPECT_EQ(decided["decision"]["marks"][0]["label"], "knife");
  EXPECT_EQ(decided["bag"]["level"], 2);
  EXPECT_EQ(decided["bag"]["status"], "queued");
  call("GET", "/api/v1/volumes/" + volume, sam, {}, 404);
  call("POST", path, sam, json{{"leaseToken", token}, {"verdict", "clear"}}.dump(), 409);

  // Level 2: not for a screener; a supervisor decides it for good.
  call("POST", "/api/v1/bags/next", sam, R"({"level": 2})", 403);
  EXPECT_EQ(call("POST", "/api/v1/bags/next", sam)["bag"], nullptr);
  const json second = call("POST", "/api/v1/bags/next", sue, R"({"level": 2})");
  ASSERT_EQ(second["bag"]["id"], id);
  look(id, sue);
  const json final = call("POST", path, sue,
                          json{{"leaseToken", second["lease"]["token"]}, {"verdict", "clear"}}.dump());
  EXPECT_EQ(final["bag"]["status"], "decided");
  EXPECT_EQ(final["bag"]["finalVerdict"], "clear");

  // The supervisor's views: the trail filtered by bag and by user, the history with both decisions.
  const json trail = call("GET", "/api/v1/audit?bag=" + std::to_string(id), sue);
  std::vector<std::string> actions;
  for (const auto& r : trail["records"]) actions.push_back(r["action"]);
  EXPECT_EQ(actions, (std::vector<std::string>{"bag.added", "bag.assigned", "bag.decided", "bag.assigned", "bag.decided"}));
  EXPECT_EQ(trail["records"][2]["payload"]["marks"][0]["label"], "knife");
  const json sues = call("GET", "/api/v1/audit?user=sue", sue);
  for (const auto& r : sues["records"]) EXPECT_EQ(r["user"], "sue");
  EXPECT_EQ(call("GET", "/api/v1/audit?from=2999-01-01", sue)["records"].size(), 0u);
  call("GET", "/api/v1/audit?from=soon", sue, {}, 400);
  call("GET", "/api/v1/audit?limit=100000", sue, {}, 400);
  const json history = call("GET", "/api/v1/bags/" + std::to_string(id), sue);
  EXPECT_EQ(history["decisions"].size(), 2u);
  const json figures = call("GET", "/api/v1/screeners", sue);
  EXPECT_EQ(figures["decisions"].size(), 2u);
  EXPECT_TRUE(screening().store().verifyAudit().ok);
}

// A bag's scan is for the screener holding it and for supervisors: another screener, or automation, finds no such
// volume, by REST (list, details, render, pick) and by a session, and the holder loses it when the bag is decided.
TEST_F(ScreeningTest, ABagsVolumeIsSeenOnlyByItsHolderAndSupervisors) {
  ServerConfig c = config();
  c.backends.backend = "cpu";
  start(c);
  const Headers scanner = as("scanner", "automation");
  const Headers sam = as("sam", "screener");
  const Headers eve = as("eve", "screener");
  const Headers sue = as("sue", "supervisor");
  call("POST", "/api/v1/bags?format=nrrd", scanner, testing::makeNrrdBytes(24), 201, "application/octet-stream");
  const json next = call("POST", "/api/v1/bags/next", sam, "{}");
  const std::string volume = next["volume"];
  const std::string token = next["lease"]["token"];
  const json view{{"width", 32}, {"height", 24}, {"camera", {{"eye", {48, -200, 48}}, {"center", {48, 48, 48}}}}};
  json renderBody = view;
  renderBody["volume"] = volume;
  renderBody["format"] = "png";
  const std::string render = renderBody.dump();
  json pickBody = view;
  pickBody["volume"] = volume;
  pickBody["px"] = {16, 12};
  const auto listed = [&](const Headers& who) {
    const json list = call("GET", "/api/v1/volumes", who);
    for (const json& v : list["volumes"]) {
      if (v["id"] == volume) return true;
    }
    return false;
  };
  EXPECT_TRUE(listed(sam));
  EXPECT_TRUE(listed(sue));
  EXPECT_FALSE(listed(eve));
  EXPECT_FALSE(listed(scanner));
  call("GET", "/api/v1/volumes/" + volume, sam);
  call("GET", "/api/v1/volumes/" + volume, sue);
  for (const Headers& who : {eve, scanner}) {
    EXPECT_EQ(call("GET", "/api/v1/volumes/" + volume, who, {}, 404)["error"]["code"], "unknown_volume");
    EXPECT_EQ(call("POST", "/api/v1/render", who, render, 404)["error"]["code"], "unknown_volume");
    EXPECT_EQ(call("POST", "/api/v1/pick", who, pickBody.dump(), 404)["error"]["code"], "unknown_volume");
  }
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/render", render, "application/json", sam).status, 200u);
  EXPECT_EQ(httpRequest(port(), "POST", "/api/v1/render", render, "application/json", sue).status, 200u);

  // A session of another screener cannot open it; the holder's can.
  const auto openAs = [&](const Headers& who) {
    testing::WsClient::Options options;
    options.headers = who;
    testing::WsClient client(port(), options);
    client.send(json{{"type", "open"}, {"id", 1}, {"volume", volume}, {"width", 32}, {"height", 24}}.dump());
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (std::chrono::steady_clock::now() < deadline) {
      const auto message = client.next(1s);
      if (!message || message->binary) continue;
      const json reply = message->json();
      if (reply["type"] == "state") return std::string("opened");
      if (reply["type"] == "error") return reply["error"]["code"].get<std::string>();
    }
    return std::string("nothing");
  };
  EXPECT_EQ(openAs(eve), "unknown_volume");
  EXPECT_EQ(openAs(sam), "opened");

  // Decided, the bag is nobody's: the screener who held it no longer sees it either.
  look(next["bag"]["id"].get<std::int64_t>(), sam);
  call("POST", "/api/v1/bags/" + std::to_string(next["bag"]["id"].get<std::int64_t>()) + "/decision", sam,
       json{{"leaseToken", token}, {"verdict", "clear"}}.dump());
  EXPECT_FALSE(listed(sam));
}

// A session's hello lists the volumes its caller may open: for a screener the served ones and the bag they hold,
// not another screener's nor the queued bags loaded ahead; a supervisor sees them all, automation none of the bags.
TEST_F(ScreeningTest, AHelloListsOnlyTheVolumesTheCallerMayOpen) {
  ServerConfig c = config();
  c.backends.backend = "cpu";
  c.demoSize = 16;
  start(c);
  const Headers scanner = as("scanner", "automation");
  for (int i = 0; i < 3; ++i) {
    call("POST", "/api/v1/bags?format=nrrd", scanner, testing::makeNrrdBytes(8), 201, "application/octet-stream");
  }
  EXPECT_EQ(call("POST", "/api/v1/bags/next", as("sam", "screener"), "{}")["volume"], "bag-1");
  EXPECT_EQ(call("POST", "/api/v1/bags/next", as("eve", "screener"), "{}")["volume"], "bag-2");
  using Ids = std::set<std::string>;
  const auto listed = [&](const Headers& who) {
    Ids ids;
    const json list = call("GET", "/api/v1/volumes", who);
    for (const json& v : list["volumes"]) ids.insert(v["id"].get<std::string>());
    return ids;
  };
  // The third bag is loaded ahead: resident, queued, nobody's.
  ASSERT_TRUE(testing::waitUntil([&] { return listed(as("sue", "supervisor")).contains("bag-3"); }, 20s))
      << ::testing::PrintToString(listed(as("sue", "supervisor")));
  const auto hello = [&](const Headers& who) {
    testing::WsClient::Options options;
    options.headers = who;
    testing::WsClient client(port(), options);
    Ids ids;
    const auto message = client.nextOfType("hello", 10s);
    if (message) {
      for (const json& id : (*message)["volumes"]) ids.insert(id.get<std::string>());
    }
    return ids;
  };
  EXPECT_EQ(hello(as("sam", "screener")), (Ids{"demo-bag", "bag-1"}));
  EXPECT_EQ(hello(as("eve", "screener")), (Ids{"demo-bag", "bag-2"}));
  EXPECT_EQ(hello(as("ann", "screener")), (Ids{"demo-bag"}));
  EXPECT_EQ(hello(scanner), (Ids{"demo-bag"}));
  EXPECT_EQ(hello(as("sue", "supervisor")), (Ids{"demo-bag", "bag-1", "bag-2", "bag-3"}));
  // The hello and the volume list agree.
  EXPECT_EQ(hello(as("sam", "screener")), listed(as("sam", "screener")));
}

// An upload whose metadata the store refuses is answered 400 and leaves no scan in the upload folder (a good
// scan or a broken one alike); an accepted upload keeps exactly its one file.
TEST_F(ScreeningTest, AnUploadRefusedForItsMetadataLeavesNoScanBehind) {
  start(config());
  const Headers scanner = as("scanner", "automation");
  const fs::path uploads = dir_.path() / "state" / "bags";
  const auto files = [&] {
    std::size_t n = 0;
    for ([[maybe_unused]] const auto& entry : fs::directory_iterator(uploads)) ++n;
    return n;
  };
  call("POST", "/api/v1/bags?format=nrrd&flight=LH123", scanner, testing::makeNrrdBytes(8), 201,
       "application/octet-stream");
  ASSERT_EQ(files(), 1u);
  const std::string longFlight(screening::kMaxFlightBytes + 1, 'F');
  for (const std::string& query : {"flight=" + longFlight, std::string("scanner=CT%0A3"),
                                   "scanner=" + std::string(screening::kMaxScannerBytes + 1, 's')}) {
    for (const std::string& scan : {testing::makeNrrdBytes(8), kBrokenNrrd}) {
      const json refused =
          call("POST", "/api/v1/bags?format=nrrd&" + query, scanner, scan, 400, "application/octet-stream");
      EXPECT_EQ(refused["error"]["code"], "invalid_input") << query << ": " << refused.dump();
      EXPECT_EQ(files(), 1u) << query << ": the refused upload's scan was left behind";
    }
  }
  const json summary = call("GET", "/api/v1/bags", as("sue", "supervisor"));
  EXPECT_EQ(summary["queues"]["level1"]["queued"], 1);
  EXPECT_EQ(summary["queues"]["rejected"], 0);
}

TEST_F(ScreeningTest, ResidentBagsAreBounded) {
  ServerConfig c = config();
  c.screening.maxResidentBags = 2;
  start(c);
  for (int i = 0; i < 3; ++i) {
    call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(8), 201,
         "application/octet-stream");
  }
  EXPECT_FALSE(call("POST", "/api/v1/bags/next", as("a", "screener"))["bag"].is_null());
  EXPECT_FALSE(call("POST", "/api/v1/bags/next", as("b", "screener"))["bag"].is_null());
  // Both resident bags are held: a third screener waits, and the bag stays in the queue.
  const json busy = call("POST", "/api/v1/bags/next", as("c", "screener"), {}, 503);
  EXPECT_EQ(busy["error"]["code"], "busy");
  EXPECT_EQ(call("GET", "/api/v1/bags", as("c", "screener"))["queues"]["level1"]["queued"], 1);
  EXPECT_EQ(screening().residentBags(), 2u);
}

// The first queued bags are loaded before anyone asks, into free room only: one place stays free for a claim, and
// bags held by screeners are never pushed out for them.
TEST_F(ScreeningTest, TheFirstQueuedBagsAreLoadedAheadIntoFreeRoomOnly) {
  ServerConfig c = config();
  c.screening.maxResidentBags = 4;
  c.screening.prefetchBags = 2;
  start(c);
  const Headers sue = as("sue", "supervisor");
  for (int i = 0; i < 5; ++i) {
    call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(8), 201,
         "application/octet-stream");
  }
  const auto resident = [&] {
    std::set<std::string> ids;
    const json list = call("GET", "/api/v1/volumes", sue);
    for (const json& v : list["volumes"]) ids.insert(v["id"].get<std::string>());
    return ids;
  };
  using Ids = std::set<std::string>;
  ASSERT_TRUE(testing::waitUntil([&] { return resident() == Ids{"bag-1", "bag-2"}; }, 20s)) << ::testing::PrintToString(resident());
  // Loaded ahead with the CPU's tables of their default view, so that their first frame waits for none.
  const auto tablesBuilt = [&](const std::string& id) {
    const session::VolumeHandle handle = server_->services().volumes().find(id);
    if (!handle) return false;
    const PreparedFrame frame =
        prepareFrame(handle->loaded.volume, &handle->loaded.ranges, session::defaultView(*handle, 64, 48));
    return handle->loaded.unitNormalsBuilt() &&
           handle->loaded.clearDistancesBuilt(clearCellLevel(frame.params.transferFunction.visibleFrom));
  };
  EXPECT_TRUE(testing::waitUntil([&] { return tablesBuilt("bag-1") && tablesBuilt("bag-2"); }, 20s));
  // Claimed, the first is held; the head moved on, and the next two are loaded: four in all would leave no place
  // for a claim, so only bag 3 comes.
  const json first = call("POST", "/api/v1/bags/next", as("a", "screener"));
  EXPECT_EQ(first["bag"]["id"], 1);
  ASSERT_TRUE(testing::waitUntil([&] { return resident() == Ids{"bag-1", "bag-2", "bag-3"}; }, 20s))
      << ::testing::PrintToString(resident());
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(resident(), (Ids{"bag-1", "bag-2", "bag-3"}));
  // Decided, it leaves; its place goes to the next bag ahead.
  look(1, as("a", "screener"));
  call("POST", "/api/v1/bags/1/decision", as("a", "screener"),
       json{{"leaseToken", first["lease"]["token"]}, {"verdict", "clear"}}.dump());
  ASSERT_TRUE(testing::waitUntil([&] { return resident() == Ids{"bag-2", "bag-3"}; }, 20s))
      << ::testing::PrintToString(resident());
  // Screeners hold three; the one free place is a claim's, never a prefetch's.
  for (const char* who : {"b", "c", "d"}) EXPECT_FALSE(call("POST", "/api/v1/bags/next", as(who, "screener"))["bag"].is_null());
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(resident(), (Ids{"bag-2", "bag-3", "bag-4"}));
  EXPECT_FALSE(call("POST", "/api/v1/bags/next", as("e", "screener"))["bag"].is_null());
  EXPECT_EQ(resident(), (Ids{"bag-2", "bag-3", "bag-4", "bag-5"}));
}

// The next still frame (interactive ones skipped), or none in time.
std::optional<testing::WsMessage> nextStill(testing::WsClient& client) {
  for (int i = 0; i < 200; ++i) {
    auto frame = client.nextFrame(20s);
    if (!frame) return std::nullopt;
    if (frame->header().flags & protocol::FrameHeader::kStill) return frame;
  }
  return std::nullopt;
}

int runUnveil(const std::vector<std::string>& args) {
  std::string command = UNVEIL_EXECUTABLE;
  for (const auto& a : args) command += " '" + a + "'";
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST_F(ScreeningTest, SessionCommandsTakeAndDecideBagsAndEveryStillFrameReplaysToItsRecordedHash) {
  ServerConfig c = config();
  c.backends.backend = "cpu";
  start(c);
  const json bag = call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(24), 201,
                        "application/octet-stream");
  const std::int64_t id = bag["id"];
  testing::WsClient::Options options;
  options.headers = as("sam", "screener");
  testing::WsClient client(port(), options);

  // Hostile bag commands: each an error naming the command, the session goes on.
  client.send(R"({"type": "bag.decide", "id": 1, "verdict": "clear"})");
  auto error = client.nextOfType("error", 10s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "lease_lost");
  EXPECT_EQ((*error)["id"], 1);
  client.send(R"({"type": "bag.fly", "id": 2})");
  error = client.nextOfType("error", 10s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "unknown_type");
  client.send(R"({"type": "bag.next", "id": 3, "level": 7})");
  error = client.nextOfType("error", 10s);
  ASSERT_TRUE(error);
  EXPECT_EQ((*error)["error"]["code"], "out_of_range");
  EXPECT_EQ((*error)["error"]["field"], "level");

  client.send(R"({"type": "bag.next", "id": 4})");
  const auto taken = client.nextOfType("bag", 20s);
  ASSERT_TRUE(taken);
  EXPECT_EQ((*taken)["id"], 4);
  ASSERT_EQ((*taken)["bag"]["id"], id);
  const std::string volume = (*taken)["volume"];
  EXPECT_FALSE(taken->contains("lease")) << "the session keeps its lease token to itself";

  client.send(json{{"type", "open"}, {"id", 5}, {"volume", volume}, {"width", 64}, {"height", 48}}.dump());
  ASSERT_TRUE(nextStill(client));
  client.send(R"({"type": "camera", "id": 6, "orbit": [25, 10]})");
  ASSERT_TRUE(nextStill(client));
  client.send(R"({"type": "lens.select", "id": 7, "px": [32, 24]})");
  ASSERT_TRUE(nextStill(client));

  client.send(R"({"type": "bag.decide", "id": 8, "verdict": "suspect",
                  "marks": [{"pointMm": [24, 24, 24], "label": "gun", "note": "grip"}]})");
  const auto decided = client.nextOfType("decided", 20s);
  ASSERT_TRUE(decided);
  EXPECT_EQ((*decided)["decision"]["verdict"], "suspect");
  EXPECT_EQ((*decided)["decision"]["marks"][0]["label"], "gun");
  EXPECT_EQ((*decided)["bag"]["level"], 2);
  client.send(R"({"type": "bag.decide", "id": 9, "verdict": "clear"})");
  // The decided bag's volume leaves memory, which the session is told (volume_removed) whenever that happens
  // relative to the second decision; that decision itself is refused.
  do {
    error = client.nextOfType("error", 10s);
    ASSERT_TRUE(error);
  } while ((*error)["error"]["code"] == "volume_removed");
  EXPECT_EQ((*error)["error"]["code"], "lease_lost");

  // The trail: the commands with the view after them, and each still frame's pixel hash.
  screening().flushAudit();
  screening::AuditFilter filter;
  filter.bagId = id;
  filter.limit = screening::kMaxPageLimit;
  int commands = 0;
  int stills = 0;
  for (const auto& record : screening().store().listAudit(filter)) {
    const json payload = json::parse(record.payload);
    if (record.action == "session.command") {
      ++commands;
      EXPECT_EQ(record.user, "sam");
      EXPECT_TRUE(payload["view"].contains("camera")) << record.payload;
      EXPECT_FALSE(payload["commands"].empty());
    }
    if (record.action == "frame.still") {
      ++stills;
      EXPECT_EQ(payload["pixelSha256"].get<std::string>().size(), 64u);
    }
  }
  EXPECT_GE(commands, 3);
  EXPECT_GE(stills, 3);
  EXPECT_TRUE(screening().store().verifyAudit().ok);

  // Replayed on the CPU backend from the trail alone, each still frame has the recorded pixels.
  const std::string spec = "sqlite:" + (dir_.path() / "state" / "screening.db").string();
  const fs::path out = dir_.path() / "replay";
  EXPECT_EQ(runUnveil({"replay", "--store", spec, "--bag", std::to_string(id), "--user", "sam", "--out", out.string()}), 0);
  std::ifstream lines(out / "replay.jsonl");
  int replayed = 0;
  for (std::string line; std::getline(lines, line);) {
    const json entry = json::parse(line);
    EXPECT_TRUE(entry["match"].get<bool>()) << line;
    EXPECT_TRUE(fs::exists(out / entry["file"].get<std::string>()));
    ++replayed;
  }
  EXPECT_EQ(replayed, stills);
  // Another user's frames: none.
  EXPECT_EQ(runUnveil({"replay", "--store", spec, "--bag", std::to_string(id), "--user", "eve", "--out",
                       (dir_.path() / "replay-eve").string()}),
            1);

  // The supervisor's replay through the server (the page's): the list, then each frame rendered again.
  const Headers sue = as("sue", "supervisor");
  const std::string base = "/api/v1/bags/" + std::to_string(id) + "/replay";
  const json list = call("GET", base + "?user=sam", sue);
  ASSERT_EQ(list["frames"].size(), static_cast<std::size_t>(stills));
  EXPECT_FALSE(list["truncated"].get<bool>());
  EXPECT_TRUE(call("GET", base + "?user=eve", sue)["frames"].empty());
  std::int64_t lastSeq = 0;
  for (const json& frame : list["frames"]) {
    ASSERT_FALSE(frame.contains("error")) << frame;
    EXPECT_GT(frame["seq"].get<std::int64_t>(), lastSeq);
    lastSeq = frame["seq"];
    const auto res = httpRequest(port(), "GET", base + "/frame?seq=" + std::to_string(lastSeq), {}, {}, sue);
    ASSERT_EQ(res.status, 200u) << res.body;
    EXPECT_EQ(res.contentType, "image/png");
    EXPECT_EQ(res.header("X-Recorded-Sha256"), frame["pixelSha256"]);
    EXPECT_EQ(res.header("X-Replayed-Sha256"), frame["pixelSha256"]);
    EXPECT_EQ(res.header("X-Pixels-Match"), "true");
    const ImageRgba8 image = decodePng(std::span(reinterpret_cast<const std::uint8_t*>(res.body.data()), res.body.size()));
    EXPECT_EQ(image.width, frame["width"].get<int>());
    EXPECT_EQ(image.height, frame["height"].get<int>());
  }
  // Refused: a screener, a missing or foreign seq, a record that is not a still frame, an unknown bag.
  call("GET", base, as("sam", "screener"), {}, 403);
  call("GET", base + "/frame?seq=" + std::to_string(lastSeq), as("sam", "screener"), {}, 403);
  EXPECT_EQ(call("GET", base + "/frame", sue, {}, 400)["error"]["field"], "seq");
  EXPECT_EQ(call("GET", base + "/frame?seq=abc", sue, {}, 400)["error"]["field"], "seq");
  std::int64_t commandSeq = 0;
  for (const auto& record : screening().store().listAudit(filter)) {
    if (record.action == "session.command") commandSeq = record.seq;
  }
  EXPECT_EQ(call("GET", base + "/frame?seq=" + std::to_string(commandSeq), sue, {}, 404)["error"]["field"], "seq");
  EXPECT_EQ(call("GET", base + "/frame?seq=99999999", sue, {}, 404)["error"]["field"], "seq");
  EXPECT_EQ(call("GET", base + "?user=" + std::string(4000, 'x'), sue, {}, 400)["error"]["code"], "invalid_input");
  EXPECT_EQ(call("GET", base + "?user=%00%ff%2F..", sue, {}, 400)["error"]["code"], "invalid_input");
  EXPECT_TRUE(call("GET", base + "?user=..%2F..%2Fetc", sue)["frames"].empty());
  EXPECT_EQ(call("GET", base + "/frame?seq=-5", sue, {}, 400)["error"]["field"], "seq");
  EXPECT_EQ(call("GET", base + "/frame?seq=99999999999999999999", sue, {}, 400)["error"]["field"], "seq");
  call("GET", "/api/v1/bags/99999/replay", sue, {}, 404);
  call("GET", "/api/v1/bags/99999/replay/frame?seq=1", sue, {}, 404);
}

// 32 screeners on one store: every bag handed out once, none lost, the chain intact.
void runConcurrentScreeners(ScreeningTest& test, std::uint16_t port, session::ScreeningService& service) {
  constexpr int kScreeners = 32;
  constexpr int kBags = 96;
  for (int i = 0; i < kBags; ++i) {
    const auto r = httpRequest(port, "POST", "/api/v1/bags?format=nrrd", testing::makeNrrdBytes(4),
                               "application/octet-stream", as("scanner", "automation"));
    ASSERT_EQ(r.status, 201u) << r.body;
  }
  std::mutex mutex;
  std::map<std::int64_t, std::string> decidedBy;
  std::vector<std::string> failures;
  std::vector<std::thread> threads;
  for (int s = 0; s < kScreeners; ++s) {
    threads.emplace_back([&, s] {
      const Headers who = as("screener" + std::to_string(s), "screener");
      for (;;) {
        const auto next = httpRequest(port, "POST", "/api/v1/bags/next", {}, "application/json", who);
        // A full request queue answers 503 with Retry-After, as to any client: try again.
        if (next.status == 503) {
          std::this_thread::sleep_for(5ms);
          continue;
        }
        if (next.status != 200) {
          std::lock_guard lock(mutex);
          failures.push_back("next: " + next.body);
          return;
        }
        const json body = json::parse(next.body);
        if (body["bag"].is_null()) return;
        const std::int64_t id = body["bag"]["id"];
        const json look{{"volume", body["volume"]}, {"width", 16}, {"height", 16}, {"camera", {{"eye", {2, -30, 2}}, {"center", {2, 2, 2}}}}};
        auto shown = httpRequest(port, "POST", "/api/v1/render", look.dump(), "application/json", who);
        for (int retry = 0; shown.status == 503 && retry < 12000; ++retry) {  // a minute of 503s at most
          std::this_thread::sleep_for(5ms);
          shown = httpRequest(port, "POST", "/api/v1/render", look.dump(), "application/json", who);
        }
        if (shown.status != 200) {
          std::lock_guard lock(mutex);
          failures.push_back("render " + std::to_string(id) + ": " + shown.body);
          return;
        }
        const auto decided = httpRequest(port, "POST", "/api/v1/bags/" + std::to_string(id) + "/decision",
                                         json{{"leaseToken", body["lease"]["token"]}, {"verdict", "clear"}}.dump(),
                                         "application/json", who);
        std::lock_guard lock(mutex);
        if (decided.status != 200) {
          failures.push_back("decide " + std::to_string(id) + ": " + decided.body);
          return;
        }
        if (!decidedBy.emplace(id, who[0].second).second) failures.push_back("bag " + std::to_string(id) + " twice");
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_TRUE(failures.empty()) << failures.front();
  EXPECT_EQ(decidedBy.size(), static_cast<std::size_t>(kBags));
  const auto counts = service.store().queueCounts();
  EXPECT_EQ(counts.decidedClear, kBags);
  EXPECT_EQ(counts.level1.queued + counts.level1.assigned, 0);
  // A prefetch round that listed a bag before it was claimed may load it after its decision and unload it again.
  EXPECT_TRUE(testing::waitUntil([&] { return service.residentBags() == 0; }, 10s)) << service.residentBags();
  EXPECT_TRUE(service.store().verifyAudit().ok);
  (void)test;
}

// A decision sent right behind view commands does not overtake them: they are applied to the bag's volume (no
// not_open) and recorded before the decision in the trail.
TEST_F(ScreeningTest, ADecisionWaitsForTheViewCommandsSentBeforeIt) {
  ServerConfig c = config();
  c.backends.backend = "cpu";
  start(c);
  call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(24), 201,
       "application/octet-stream");
  testing::WsClient::Options options;
  options.headers = as("sam", "screener");
  testing::WsClient client(port(), options);
  client.send(R"({"type": "bag.next", "id": 1})");
  const auto taken = client.nextOfType("bag", 20s);
  ASSERT_TRUE(taken);
  client.send(json{{"type", "open"}, {"id", 2}, {"volume", (*taken)["volume"]}, {"width", 64}, {"height", 48}}.dump());
  ASSERT_TRUE(nextStill(client));
  for (int id = 3; id < 9; ++id) client.send(json{{"type", "camera"}, {"id", id}, {"orbit", {5, 0}}}.dump());
  client.send(R"({"type": "bag.decide", "id": 9, "verdict": "clear"})");
  std::vector<std::string> errors;
  std::optional<json> decided;
  for (auto message = client.next(20s); message && !decided; message = client.next(20s)) {
    if (message->binary) continue;
    const json j = message->json();
    // The decided bag's volume leaves the server: the session is told so (before or after `decided`).
    if (j["type"] == "error" && j["error"]["code"] != "volume_removed") errors.push_back(j.dump());
    if (j["type"] == "decided") decided = j;
  }
  ASSERT_TRUE(decided);
  EXPECT_TRUE(errors.empty()) << errors.front();
  std::int64_t lastCommandSeq = 0, decidedSeq = 0;
  screening::AuditFilter filter;
  filter.limit = screening::kMaxPageLimit;
  for (const auto& r : screening().store().listAudit(filter)) {
    if (r.action == "session.command") lastCommandSeq = r.seq;
    if (r.action == "bag.decided") decidedSeq = r.seq;
  }
  EXPECT_GT(lastCommandSeq, 0);
  EXPECT_LT(lastCommandSeq, decidedSeq) << [&] {
    std::string trail;
    for (const auto& r : screening().store().listAudit(filter)) trail += r.action + " " + r.payload.substr(0, 160) + "\n";
    return trail;
  }();
}

// A scanner that writes DICOM writes a folder of slices: the folder is one bag, taken once it stops changing.
TEST_F(ScreeningTest, AFolderOfDicomSlicesInTheInboxIsOneBag) {
  const fs::path lung = fs::path(UNVEIL_SHARED_DATA_DIR) / "ct/lung_ct_cptac-lscc_C3N-00247";
  if (!fs::exists(lung / "000075.dcm")) GTEST_SKIP() << "shared data missing under " << UNVEIL_SHARED_DATA_DIR;
  const fs::path inbox = dir_.path() / "inbox";
  fs::create_directories(inbox / ".series-0001");
  ServerConfig c = config();
  c.screening.inboxDir = inbox;
  start(c);
  watcherListed();
  for (const char* slice : {"000075.dcm", "000096.dcm"}) fs::copy_file(lung / slice, inbox / ".series-0001" / slice);
  EXPECT_EQ(screening().scanInbox(), 0) << "a folder under a dot name is still being written";
  fs::rename(inbox / ".series-0001", inbox / "series-0001");
  screening().scanInbox();
  // A slice more: the folder is still growing, so the listing starts over.
  fs::copy_file(lung / "000038.dcm", inbox / "series-0001" / "000038.dcm");
  ASSERT_TRUE(testing::waitUntil(
      [&] {
        screening().scanInbox();
        return screening().store().queueCounts().level1.queued + screening().store().queueCounts().rejected > 0;
      },
      20s));
  for (int i = 0; i < 3; ++i) EXPECT_EQ(screening().scanInbox(), 0) << "taken once";
  const json bags = call("GET", "/api/v1/bags", as("sam", "screener"));
  ASSERT_EQ(bags["bags"].size(), 1u) << bags.dump();
  EXPECT_EQ(bags["bags"][0]["status"], "queued") << bags.dump();
  EXPECT_EQ(bags["bags"][0]["fileName"], "series-0001");
  const json next = call("POST", "/api/v1/bags/next", as("sam", "screener"), "{}");
  const json volume = call("GET", "/api/v1/volumes/" + next["volume"].get<std::string>(), as("sam", "screener"));
  EXPECT_EQ(volume["dims"], json::array({512, 512, 3})) << volume.dump();
}

// A session that holds a bag keeps it however long the screener looks without a command: the session renews the
// lease (here 6 s, renewed every third of it; the claim's decode and registration come out of the first, slow
// under the sanitizers on a busy machine) while it is open; once it closes, the lease runs out and the bag goes
// back to the queue.
TEST_F(ScreeningTest, AnOpenSessionKeepsItsBagBeyondTheLeaseTime) {
  ServerConfig c = config();
  c.screening.leaseMs = 6000;
  start(c);
  call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(16), 201,
       "application/octet-stream");
  testing::WsClient::Options sam;
  sam.headers = as("sam", "screener");
  // Takes a bag and shows it: a bag is decided only once the session has shown it.
  const auto takeBag = [](testing::WsClient& client) {
    client.send(R"({"type": "bag.next", "id": 1})");
    const auto taken = client.nextOfType("bag", 20s);
    if (!taken || (*taken)["bag"].is_null()) return false;
    client.send(json{{"type", "open"}, {"id", 5}, {"volume", (*taken)["volume"]}, {"width", 32}, {"height", 24}}.dump());
    return nextStill(client).has_value();
  };
  {
    testing::WsClient client(port(), sam);
    ASSERT_TRUE(takeBag(client));
    std::this_thread::sleep_for(15000ms);  // two and a half lease times without a command
    screening().store().sweepExpiredLeases(screening::TimeMs{std::chrono::duration_cast<std::chrono::milliseconds>(
        std::chrono::system_clock::now().time_since_epoch()).count()});
    EXPECT_EQ(countAudit("lease.expired"), 0);
    EXPECT_GE(countAudit("lease.renewed"), 2);
    client.send(R"({"type": "bag.decide", "id": 2, "verdict": "clear"})");
    const auto decided = client.nextOfType("decided", 20s);
    ASSERT_TRUE(decided);
    EXPECT_EQ((*decided)["bag"]["status"], "decided");
  }
  // A second bag, taken and left with the session closed: it goes back.
  call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(16), 201,
       "application/octet-stream");
  {
    testing::WsClient client(port(), sam);
    ASSERT_TRUE(takeBag(client));
  }
  ASSERT_TRUE(testing::waitUntil(
      [&] {
        screening().store().sweepExpiredLeases(screening::TimeMs{std::chrono::duration_cast<std::chrono::milliseconds>(
            std::chrono::system_clock::now().time_since_epoch()).count()});
        return screening().store().queueCounts().level1.queued == 1;
      },
      30s));
  EXPECT_EQ(countAudit("lease.expired"), 1);
}

// The voxels of a NRRD's raw data, as the scan has them (no threat).
std::string nrrdData(const std::string& nrrd) { return nrrd.substr(nrrd.find("\n\n") + 2); }

// Threat image projection in the queue: with --tip-rate 1 every level-1 assignment carries a threat the screener is
// not told about; the decision on it is scored (a clear is a miss, a mark on the threat a hit), answered with the
// threat, where it is, a point on it and its outline, while the volume still holds it; the same bag comes back
// without it to be decided for real, and its time stops at the scored decision. The figures per screener count
// the events.
TEST_F(ScreeningTest, ProjectedThreatsAreScoredThenTheBagIsScreenedForRealAndCounted) {
  ServerConfig c = config();
  c.screening.tipRate = 1.0;
  c.screening.tipSeed = 5;
  start(c);
  const Headers scanner = as("belt", "automation");
  const Headers sam = as("sam", "screener");
  const Headers boss = as("ada", "supervisor");
  const std::string bag = packedBagNrrd(112, 2.5f);
  for (int i = 0; i < 2; ++i) {
    call("POST", "/api/v1/bags?format=nrrd", scanner, packedBagNrrd(112, 2.5f, true, i + 1), 201, "application/octet-stream");
  }
  const auto voxels = [&](std::int64_t id) {
    const session::VolumeHandle handle = server_->services().volumes().find("bag-" + std::to_string(id));
    if (!handle) return std::string();
    const auto bytes = handle->loaded.volume.bytes();
    return std::string(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  };
  const auto nowMs = [] {
    return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  };
  for (int round = 0; round < 2; ++round) {
    const json next = call("POST", "/api/v1/bags/next", sam, "{}");
    ASSERT_FALSE(next["bag"].is_null());
    const auto id = next["bag"]["id"].get<std::int64_t>();
    const std::string token = next["lease"]["token"];
    const std::int64_t assignedMs = next["bag"]["holder"]["assignedMs"];
    EXPECT_EQ(next["resumed"], false);
    // Nothing the screener gets says so.
    EXPECT_EQ(next.dump().find("tip"), std::string::npos) << next.dump();
    ASSERT_EQ(screening().activeTips(), 1u) << "no threat fitted: " << countAudit("tip.skipped") << " skipped";
    EXPECT_NE(voxels(id), nrrdData(bag)) << "the volume holds the threat";
    // Where it went is in the trail (for supervisors), with what projects it again; a hit is a mark on it.
    screening::AuditFilter filter;
    filter.bagId = id;
    filter.limit = screening::kMaxPageLimit;
    json projected;
    for (const auto& r : screening().store().listAudit(filter)) {
      if (r.action == "tip.projected") projected = json::parse(r.payload);
    }
    ASSERT_TRUE(projected.is_object());
    EXPECT_EQ(projected["for"], "sam");
    for (const char* key : {"seed", "towardsViewer", "anchorMm", "pose", "originVoxel", "sizeVoxels", "digest"}) {
      EXPECT_TRUE(projected.contains(key)) << key << " in " << projected.dump();
    }
    EXPECT_FALSE(projected.contains("materialScale")) << "a packed bag has its own calibration";
    const bool markIt = round == 1;
    json decision{{"leaseToken", token}, {"verdict", markIt ? "suspect" : "clear"}};
    if (markIt) decision["marks"] = json::array({{{"pointMm", projected["anchorMm"]}, {"label", "knife"}}});
    look(id, sam);
    const json scored = call("POST", "/api/v1/bags/" + std::to_string(id) + "/decision", sam, decision.dump());
    const std::int64_t scoredMs = nowMs();
    ASSERT_TRUE(scored.contains("tip")) << scored.dump();
    EXPECT_EQ(scored["rescreen"], true);
    EXPECT_FALSE(scored.contains("decision"));
    const json& tip = scored["tip"];
    EXPECT_EQ(tip["hit"], markIt);
    EXPECT_EQ(tip["threat"], projected["threat"]);
    EXPECT_EQ(tip["centerMm"], projected["centerMm"]);
    EXPECT_EQ(tip["pointMm"], projected["anchorMm"]);
    EXPECT_EQ(tip["outlineMm"].size(), 8u);
    EXPECT_EQ(tip["hitMarginMm"], 20.0);
    const std::string message = tip["message"];
    EXPECT_NE(message.find("TIP: "), std::string::npos) << message;
    EXPECT_NE(message.find("was projected at ("), std::string::npos) << message;
    EXPECT_NE(message.find(markIt ? "The mark lay 0.0 mm from it: a hit." : "The bag was cleared: a miss."),
              std::string::npos)
        << message;
    EXPECT_EQ(tip["nearestMark"].is_null(), !markIt);
    EXPECT_EQ(scored["bag"]["status"], "assigned");
    EXPECT_EQ(screening().store().queueCounts().decidedClear, round);
    // The reveal shows the threat: the volume holds it until the screener goes on.
    EXPECT_NE(voxels(id), nrrdData(bag));
    // The same bag again, without the threat (out of the volume, then recorded); this decision is the bag's.
    std::this_thread::sleep_for(400ms);
    const json again = call("POST", "/api/v1/bags/next", sam, "{}");
    EXPECT_EQ(again["bag"]["id"], id);
    EXPECT_EQ(again["resumed"], true);
    EXPECT_EQ(screening().activeTips(), 0u);
    EXPECT_EQ(voxels(id), nrrdData(bag)) << "the bag comes back without the threat";
    look(id, sam);
    const json decided = call("POST", "/api/v1/bags/" + std::to_string(id) + "/decision", sam,
                              json{{"leaseToken", again["lease"]["token"]}, {"verdict", "clear"}}.dump());
    ASSERT_TRUE(decided.contains("decision")) << decided.dump();
    EXPECT_EQ(screening().store().queueCounts().decidedClear, round + 1);
    // Its time stopped at the scored decision, not at this one 400 ms or more later; so did what was seen of it.
    const std::int64_t durationMs = decided["decision"]["durationMs"];
    EXPECT_LE(durationMs, scoredMs - assignedMs);
    EXPECT_GE(decided["decision"]["decidedMs"].get<std::int64_t>() - assignedMs, durationMs + 400);
    json removed, viewing;
    for (const auto& r : screening().store().listAudit(filter)) {
      if (r.action == "tip.removed") removed = json::parse(r.payload);
      if (r.action == "bag.decided") viewing = json::parse(r.payload)["viewing"];
    }
    EXPECT_EQ(removed["threat"], projected["threat"]) << removed.dump();
    ASSERT_TRUE(viewing.is_object());
    EXPECT_LE(viewing["viewedMs"].get<std::int64_t>(), scoredMs - assignedMs) << viewing.dump();
    EXPECT_EQ(viewing["frames"], 1) << "the render after the reveal is not counted: " << viewing.dump();
  }
  EXPECT_EQ(countAudit("tip.projected"), 2);
  EXPECT_EQ(countAudit("tip.scored"), 2);
  EXPECT_TRUE(screening().store().verifyAudit().ok);
  // Prometheus counts them as they happened: one miss, one hit, and the two real decisions.
  const std::string metrics = httpRequest(port(), "GET", "/api/v1/metrics", "", "", boss).body;
  for (const char* line : {"unveil_screening_tip_decisions_total{result=\"hit\"} 1",
                           "unveil_screening_tip_decisions_total{result=\"miss\"} 1",
                           "unveil_screening_decisions_total{level=\"1\",verdict=\"clear\"} 2"}) {
    EXPECT_NE(metrics.find(std::string("\n") + line + "\n"), std::string::npos) << line << " in\n" << metrics;
  }

  const json stats = call("GET", "/api/v1/stats", boss);
  ASSERT_EQ(stats["screeners"].size(), 1u) << stats.dump();
  const json& row = stats["screeners"][0];
  EXPECT_EQ(row["user"], "sam");
  EXPECT_EQ(row["bags"], 2);
  EXPECT_EQ(row["tipEvents"], 2);
  EXPECT_EQ(row["tipHits"], 1);
  EXPECT_DOUBLE_EQ(row["tipHitRate"].get<double>(), 0.5);
  // Two events say little: the 95 % interval is wide around the half.
  EXPECT_LT(row["tipHitRate95"][0].get<double>(), 0.2);
  EXPECT_GT(row["tipHitRate95"][1].get<double>(), 0.8);
  EXPECT_EQ(row["falseAlarms"], 0);
  EXPECT_GT(row["bagsPerHour"].get<double>(), 0.0);
  // Both real decisions came seconds after one REST render without the lens: brief clears, in the figures.
  EXPECT_EQ(row["viewedDecisions"], 2);
  EXPECT_EQ(row["lensDecisions"], 0);
  EXPECT_EQ(row["briefClears"], 2);
  EXPECT_GE(row["medianViewedMs"].get<std::int64_t>(), 0);
  const auto csv = httpRequest(port(), "GET", "/api/v1/stats?format=csv", "", "", boss);
  EXPECT_EQ(csv.status, 200u);
  EXPECT_EQ(csv.body.substr(0, csv.body.find(',')), "user");
  EXPECT_NE(csv.body.find("\n\"sam\",2,"), std::string::npos) << csv.body;
  call("GET", "/api/v1/stats?format=xml", boss, "", 400);
  call("GET", "/api/v1/stats", sam, "", 403);
}

// An operator's own NRRD carries no calibration: without --material-scale it is screened without a threat (the
// trail says why and names the option); with a profile of its values it gets one, and the trail keeps the profile.
TEST_F(ScreeningTest, AnOperatorsNrrdGetsThreatsThroughAMaterialScaleProfile) {
  const std::string scan = packedBagNrrd(112, 2.5f, /*markedPacked=*/false);
  {
    ServerConfig c = config();
    c.screening.tipRate = 1.0;
    c.screening.tipSeed = 5;
    start(c);
    call("POST", "/api/v1/bags?format=nrrd", as("belt", "automation"), scan, 201, "application/octet-stream");
    ASSERT_FALSE(call("POST", "/api/v1/bags/next", as("sam", "screener"), "{}")["bag"].is_null());
    EXPECT_EQ(screening().activeTips(), 0u);
    screening::AuditFilter filter;
    filter.limit = screening::kMaxPageLimit;
    std::string reason;
    for (const auto& r : screening().store().listAudit(filter)) {
      if (r.action == "tip.skipped") reason = json::parse(r.payload)["reason"];
    }
    EXPECT_NE(reason.find("--material-scale"), std::string::npos) << reason;
    server_.reset();
  }
  ServerConfig c = config();
  c.screening.storeSpec = "sqlite:" + (dir_.path() / "state" / "profiled.db").string();
  c.screening.tipRate = 1.0;
  c.screening.tipSeed = 5;
  // The packer's scale, as the operator would read it off their scanner's figures.
  c.screening.tipMaterialScale = "air=0,fabric=10800,water=16800,plastic=19800,ceramic=33000,steel=55200";
  start(c);
  call("POST", "/api/v1/bags?format=nrrd", as("belt", "automation"), scan, 201, "application/octet-stream");
  const json next = call("POST", "/api/v1/bags/next", as("sam", "screener"), "{}");
  ASSERT_FALSE(next["bag"].is_null());
  ASSERT_EQ(screening().activeTips(), 1u) << countAudit("tip.skipped") << " skipped";
  screening::AuditFilter filter;
  filter.bagId = next["bag"]["id"].get<std::int64_t>();
  filter.limit = screening::kMaxPageLimit;
  json projected;
  for (const auto& r : screening().store().listAudit(filter)) {
    if (r.action == "tip.projected") projected = json::parse(r.payload);
  }
  ASSERT_TRUE(projected.is_object());
  EXPECT_EQ(projected["calibration"], "material-scale profile");
  EXPECT_EQ(projected["materialScale"], c.screening.tipMaterialScale);
}

// A TIP round in a session, replayed: the frames recorded while the threat was in the bag are rendered with it
// projected again from the tip.projected record, the ones after with the bag alone, and every one matches.
TEST_F(ScreeningTest, ReplayProjectsTheSameThreatAgainSoATipBagsFramesMatch) {
  ServerConfig c = config();
  c.backends.backend = "cpu";
  c.screening.tipRate = 1.0;
  c.screening.tipSeed = 5;
  start(c);
  const json bag = call("POST", "/api/v1/bags?format=nrrd", as("belt", "automation"), packedBagNrrd(112, 2.5f), 201,
                        "application/octet-stream");
  const std::int64_t id = bag["id"];
  testing::WsClient::Options options;
  options.headers = as("sam", "screener");
  testing::WsClient client(port(), options);
  client.send(R"({"type": "bag.next", "id": 1})");
  const auto taken = client.nextOfType("bag", 30s);
  ASSERT_TRUE(taken);
  ASSERT_EQ((*taken)["bag"]["id"], id);
  ASSERT_EQ(screening().activeTips(), 1u);
  const std::string volume = (*taken)["volume"];
  client.send(json{{"type", "open"}, {"id", 2}, {"volume", volume}, {"width", 64}, {"height", 48}}.dump());
  ASSERT_TRUE(nextStill(client));
  client.send(R"({"type": "camera", "id": 3, "orbit": [25, 10]})");
  ASSERT_TRUE(nextStill(client));
  client.send(R"({"type": "bag.decide", "id": 4, "verdict": "clear"})");
  const auto scored = client.nextOfType("decided", 20s);
  ASSERT_TRUE(scored);
  ASSERT_TRUE(scored->contains("tip")) << scored->dump();
  // The reveal: a frame with the threat still in.
  client.send(R"({"type": "camera", "id": 5, "orbit": [-10, 5]})");
  ASSERT_TRUE(nextStill(client));
  // Back without it, and decided for real.
  client.send(R"({"type": "bag.next", "id": 6})");
  const auto again = client.nextOfType("bag", 30s);
  ASSERT_TRUE(again);
  EXPECT_EQ((*again)["resumed"], true);
  client.send(json{{"type", "open"}, {"id", 7}, {"volume", volume}, {"width", 64}, {"height", 48}}.dump());
  ASSERT_TRUE(nextStill(client));
  client.send(R"({"type": "bag.decide", "id": 8, "verdict": "clear"})");
  const auto decided = client.nextOfType("decided", 20s);
  ASSERT_TRUE(decided);
  ASSERT_TRUE(decided->contains("decision")) << decided->dump();
  screening().flushAudit();

  const std::string spec = "sqlite:" + (dir_.path() / "state" / "screening.db").string();
  const fs::path out = dir_.path() / "replay-tip";
  EXPECT_EQ(runUnveil({"replay", "--store", spec, "--bag", std::to_string(id), "--user", "sam", "--out", out.string()}), 0);
  std::ifstream lines(out / "replay.jsonl");
  int withThreat = 0, without = 0;
  for (std::string line; std::getline(lines, line);) {
    const json entry = json::parse(line);
    EXPECT_TRUE(entry["match"].get<bool>()) << line;
    (entry.contains("tip") ? withThreat : without) += 1;
  }
  EXPECT_GE(withThreat, 3) << "the opening frames and the reveal's";
  EXPECT_GE(without, 1) << "the frame after the bag came back";
}

TEST_F(ScreeningTest, ThirtyTwoScreenersNeverGetOneBagTwiceOnSqlite) {
  ServerConfig c = config();
  c.screening.maxResidentBags = 64;
  c.limits.maxConcurrentRestRequests = 8;
  start(c);
  runConcurrentScreeners(*this, port(), screening());
}

TEST_F(ScreeningTest, ThirtyTwoScreenersNeverGetOneBagTwiceOnPostgres) {
  std::unique_ptr<unveil::testing::TempPostgres> postgres;
  std::string spec;
  try {
    postgres = std::make_unique<unveil::testing::TempPostgres>();
    spec = postgres->createDatabase("screening_rest");
  } catch (const std::exception& e) {
    GTEST_FAIL() << "this test needs a PostgreSQL server: " << e.what();
  }
  ServerConfig c = config(spec);
  c.screening.maxResidentBags = 64;
  start(c);
  runConcurrentScreeners(*this, port(), screening());
  server_.reset();
}

}  // namespace
}  // namespace unveil::server
