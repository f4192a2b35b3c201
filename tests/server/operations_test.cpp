// A shift's server: token changes as audit records, screening's Prometheus figures, copies of scans not queued twice.
#include <gtest/gtest.h>

#include <filesystem>
#include <thread>
#include <tuple>

#include "server/server.h"
#include "server_test_util.h"
#include "session/screening_service.h"
#include "test_client.h"

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::as;
using testing::bearer;
using testing::Headers;
namespace fs = std::filesystem;

ServerConfig withStore(const testing::TempDir& dir) {
  ServerConfig c = testing::smallServerConfig();
  c.demoSize = 0;
  c.screening.storeSpec = "sqlite:" + (dir.path() / "screening.db").string();
  c.screening.uploadDir = dir.path() / "bags";
  c.screening.inboxPoll = std::chrono::hours(1);
  c.screening.sweepInterval = std::chrono::hours(1);
  c.screening.prefetchBags = 0;
  c.screening.allowCopies = false;  // the server's default
  return c;
}

std::vector<screening::AuditRecord> recordsOf(session::ScreeningService& screening, const std::string& action) {
  screening::AuditFilter filter;
  filter.limit = screening::kMaxPageLimit;
  std::vector<screening::AuditRecord> out;
  for (auto& r : screening.store().listAudit(filter)) {
    if (r.action == action) out.push_back(std::move(r));
  }
  return out;
}

void writeTokens(const fs::path& file, const std::vector<std::tuple<std::string, std::string, std::string>>& holders) {
  json entries = json::array();
  for (const auto& [token, user, role] : holders) {
    entries.push_back(json{{"id", session::tokenId(token)}, {"user", user}, {"role", role},
                           {"hash", session::hashToken(token)}});
  }
  testing::writeFile(file.string() + ".new", json{{"tokens", entries}}.dump());
  fs::rename(file.string() + ".new", file);
}

TEST(TokenAudit, EveryChangeOfTheTokensIsAnAuditRecordWithoutItsSecret) {
  testing::TempDir dir("token-audit");
  const fs::path file = dir.path() / "tokens.json";
  const std::string admin = session::newToken(), screener = session::newToken();
  writeTokens(file, {{admin, "ada", "admin"}, {screener, "sam", "screener"}});
  ServerConfig c = withStore(dir);
  c.access.mode = AuthMode::kTokens;
  c.access.tokensFile = file;
  c.access.tokensPoll = 0s;  // the test says when the file is read again (SIGHUP's path)
  Server server(c);
  server.start();
  const std::uint16_t port = server.port();
  session::ScreeningService& screening = *server.screening();

  // By the API: added, then revoked, each under the administrator's name.
  const auto added = httpRequest(port, "POST", "/api/v1/tokens",
                                 json{{"user", "kim"}, {"role", "screener"}, {"note", "gate B"}}.dump(),
                                 "application/json", bearer(admin));
  ASSERT_EQ(added.status, 201u) << added.body;
  const json created = json::parse(added.body);
  EXPECT_EQ(created["recorded"], true);
  const std::string kim = created["token"];
  ASSERT_EQ(httpRequest(port, "GET", "/api/v1/whoami", {}, {}, bearer(kim)).status, 200u);
  const auto revoked = httpRequest(port, "DELETE", "/api/v1/tokens/" + session::tokenId(kim), {}, {}, bearer(admin));
  ASSERT_EQ(revoked.status, 200u) << revoked.body;
  EXPECT_EQ(json::parse(revoked.body)["recorded"], true);

  // By the file: sam removed, nia added (ada's entry as it was), read again at SIGHUP.
  const std::string nia = session::newToken();
  const session::TokensFile tokensFile(file);
  std::vector<session::TokenEntry> entries = tokensFile.read().entries;
  std::erase_if(entries, [&](const session::TokenEntry& e) { return e.user == "sam"; });
  entries.push_back(session::TokenEntry{session::tokenId(nia), "nia", session::Role::kSupervisor,
                                        session::hashToken(nia), ""});
  tokensFile.write(entries);
  server.reloadTokens();
  EXPECT_EQ(httpRequest(port, "GET", "/api/v1/whoami", {}, {}, bearer(screener)).status, 401u);
  // A file that does not read: told once, the tokens kept.
  testing::writeFile(file.string() + ".new", "{\"tokens\": 5}");
  fs::rename(file.string() + ".new", file);
  server.reloadTokens();
  EXPECT_EQ(httpRequest(port, "GET", "/api/v1/whoami", {}, {}, bearer(nia)).status, 200u);

  const auto addedRecords = recordsOf(screening, "access.token_added");
  ASSERT_EQ(addedRecords.size(), 1u);
  EXPECT_EQ(addedRecords[0].user, "ada");
  EXPECT_EQ(addedRecords[0].role, "supervisor") << "the store's role of an administrator";
  EXPECT_EQ(json::parse(addedRecords[0].payload), (json{{"via", "api"}, {"id", session::tokenId(kim)}, {"user", "kim"},
                                                         {"role", "screener"}, {"note", "gate B"}}));
  const auto revokedRecords = recordsOf(screening, "access.token_revoked");
  ASSERT_EQ(revokedRecords.size(), 1u);
  EXPECT_EQ(revokedRecords[0].user, "ada");
  const json r = json::parse(revokedRecords[0].payload);
  EXPECT_EQ(r["id"], session::tokenId(kim));
  EXPECT_EQ(r["user"], "kim");
  EXPECT_EQ(r["via"], "api");
  EXPECT_EQ(r["loginsEnded"], 0);
  EXPECT_EQ(r["sessionsClosed"], 0);
  const auto reloaded = recordsOf(screening, "access.tokens_reloaded");
  ASSERT_EQ(reloaded.size(), 1u) << "the API's own rewrites are no reload";
  EXPECT_EQ(reloaded[0].user, "unveil");
  EXPECT_EQ(reloaded[0].role, "system");
  const json l = json::parse(reloaded[0].payload);
  EXPECT_EQ(l["via"], "signal");
  EXPECT_EQ(l["added"], json::array({{{"id", session::tokenId(nia)}, {"user", "nia"}, {"role", "supervisor"}}}));
  EXPECT_EQ(l["removed"], json::array({{{"id", session::tokenId(screener)}, {"user", "sam"}, {"role", "screener"}}}));
  EXPECT_EQ(l["changed"], json::array());
  EXPECT_EQ(l["tokens"], 2);
  const auto failed = recordsOf(screening, "access.tokens_reload_failed");
  ASSERT_EQ(failed.size(), 1u);
  EXPECT_EQ(failed[0].user, "unveil");
  EXPECT_NE(json::parse(failed[0].payload)["reason"].get<std::string>().find("tokens.json"), std::string::npos);
  EXPECT_EQ(json::parse(failed[0].payload)["tokens"], 2);

  // No secret and no hash anywhere in the trail.
  screening::AuditFilter all;
  all.limit = screening::kMaxPageLimit;
  for (const auto& record : screening.store().listAudit(all)) {
    for (const std::string& secret : {admin, screener, kim, nia}) {
      EXPECT_EQ(record.payload.find(secret.substr(secret.find('.') + 1)), std::string::npos) << record.action;
    }
    EXPECT_EQ(record.payload.find("argon2"), std::string::npos) << record.action;
  }
  EXPECT_TRUE(screening.store().verifyAudit().ok);
}

// The value of one sample (`name{labels}`) of a Prometheus text; -1 when it is not there.
double sample(const std::string& text, const std::string& series) {
  const std::size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return -1;
  return std::stod(text.substr(at + series.size() + 2));
}

TEST(ScreeningMetrics, QueueFiguresAndEventCountsFollowTheWork) {
  testing::TempDir dir("screening-metrics");
  ServerConfig c = withStore(dir);
  c.access.mode = AuthMode::kProxy;
  c.access.trustedProxies = {parseNetwork("127.0.0.0/8")};
  Server server(c);
  server.start();
  const std::uint16_t port = server.port();
  const Headers scanner = as("belt", "automation");
  const Headers sam = as("sam", "screener");
  const Headers sue = as("sue", "supervisor");
  const auto scrape = [&] {
    const auto res = httpRequest(port, "GET", "/api/v1/metrics", {}, {}, sue);
    EXPECT_EQ(res.status, 200u);
    return res.body;
  };
  const std::string before = scrape();
  for (const char* series :
       {"unveil_screening_queue_depth{level=\"1\"}", "unveil_screening_queue_depth{level=\"2\"}",
        "unveil_screening_oldest_waiting_seconds{level=\"1\"}", "unveil_screening_bags_held{level=\"1\"}",
        "unveil_screening_decisions_total{level=\"1\",verdict=\"suspect\"}",
        "unveil_screening_decisions_total{level=\"2\",verdict=\"clear\"}",
        "unveil_screening_scans_rejected_total{stage=\"intake\"}", "unveil_screening_tip_decisions_total{result=\"hit\"}",
        "unveil_screening_tip_decisions_total{result=\"miss\"}", "unveil_screening_lease_expiries_total",
        "unveil_screening_bags_added_total{source=\"upload\"}", "unveil_screening_inbox_listings_total"}) {
    EXPECT_EQ(sample(before, series), 0) << series << " in\n" << before;
  }
  EXPECT_EQ(sample(before, "unveil_screening_store_up"), 1);
  EXPECT_NE(before.find("# TYPE unveil_screening_decisions_total counter"), std::string::npos);
  EXPECT_NE(before.find("# TYPE unveil_screening_queue_depth gauge"), std::string::npos);

  for (int i = 0; i < 2; ++i) {  // two scans, not one twice: a copy would be refused
    ASSERT_EQ(httpRequest(port, "POST", "/api/v1/bags?format=nrrd", testing::makeNrrdBytes(8 + i),
                          "application/octet-stream", scanner)
                  .status,
              201u);
  }
  const std::string brokenNrrd = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 64 64 64\nencoding: raw\n\nshort";
  EXPECT_EQ(httpRequest(port, "POST", "/api/v1/bags?format=nrrd", brokenNrrd, "application/octet-stream", scanner).status,
            400u);
  std::this_thread::sleep_for(30ms);
  const std::string queued = scrape();
  EXPECT_EQ(sample(queued, "unveil_screening_queue_depth{level=\"1\"}"), 2);
  EXPECT_GT(sample(queued, "unveil_screening_oldest_waiting_seconds{level=\"1\"}"), 0.02);
  EXPECT_EQ(sample(queued, "unveil_screening_bags_added_total{source=\"upload\"}"), 3);
  EXPECT_EQ(sample(queued, "unveil_screening_scans_rejected_total{stage=\"intake\"}"), 1);
  EXPECT_EQ(sample(queued, "unveil_screening_bags_rejected"), 1);

  // A level-1 suspect: the bag moves to level 2, and the decision is counted by level and verdict.
  const auto next = json::parse(httpRequest(port, "POST", "/api/v1/bags/next", "{}", "application/json", sam).body);
  const std::int64_t id = next["bag"]["id"];
  EXPECT_EQ(sample(scrape(), "unveil_screening_bags_held{level=\"1\"}"), 1);
  const json view{{"volume", next["volume"]}, {"width", 32}, {"height", 24},
                  {"camera", {{"eye", {4, -40, 4}}, {"center", {4, 4, 4}}}}};
  ASSERT_EQ(httpRequest(port, "POST", "/api/v1/render", view.dump(), "application/json", sam).status, 200u);
  const json decision{{"leaseToken", next["lease"]["token"]},
                      {"verdict", "suspect"},
                      {"marks", json::array({{{"pointMm", {4, 4, 4}}, {"label", "knife"}}})}};
  const auto decided = httpRequest(port, "POST", "/api/v1/bags/" + std::to_string(id) + "/decision", decision.dump(),
                                   "application/json", sam);
  ASSERT_EQ(decided.status, 200u) << decided.body;
  const std::string after = scrape();
  EXPECT_EQ(sample(after, "unveil_screening_decisions_total{level=\"1\",verdict=\"suspect\"}"), 1);
  EXPECT_EQ(sample(after, "unveil_screening_decisions_total{level=\"1\",verdict=\"clear\"}"), 0);
  EXPECT_EQ(sample(after, "unveil_screening_queue_depth{level=\"1\"}"), 1);
  EXPECT_EQ(sample(after, "unveil_screening_queue_depth{level=\"2\"}"), 1);
  EXPECT_EQ(sample(after, "unveil_screening_bags_held{level=\"1\"}"), 0);

  // A lease that runs out (the sweep, as the watcher runs it later than the lease time) is counted.
  const auto held = json::parse(httpRequest(port, "POST", "/api/v1/bags/next", "{}", "application/json", sam).body);
  ASSERT_FALSE(held["bag"].is_null());
  EXPECT_EQ(server.screening()->store().sweepExpiredLeases(held["lease"]["expiresMs"].get<std::int64_t>() + 1), 1);
  const std::string expired = scrape();
  EXPECT_EQ(sample(expired, "unveil_screening_lease_expiries_total"), 1);
  EXPECT_EQ(sample(expired, "unveil_screening_queue_depth{level=\"1\"}"), 1);
}

// A scan already in the store under another name is not queued again: a copy in the inbox is kept as rejected
// naming the earlier bag, an identical upload is refused with 409 naming it, and nothing of it is kept.
TEST(DuplicateScans, AByteIdenticalScanUnderANewNameOrUploadedAgainIsNotQueuedTwice) {
  testing::TempDir dir("duplicate-scans");
  const fs::path inbox = dir.path() / "inbox";
  fs::create_directories(inbox);
  ServerConfig c = withStore(dir);
  c.access.mode = AuthMode::kProxy;
  c.access.trustedProxies = {parseNetwork("127.0.0.0/8")};
  c.screening.inboxDir = inbox;
  Server server(c);
  server.start();
  session::ScreeningService& screening = *server.screening();
  const std::uint16_t port = server.port();
  const Headers scanner = as("belt", "automation");
  const auto bags = [&](const std::string& status) {
    return json::parse(httpRequest(port, "GET", "/api/v1/bags?status=" + status, {}, {}, scanner).body)["bags"];
  };
  const auto listTwice = [&] {
    screening.scanInbox();
    screening.scanInbox();
  };
  const std::string scan = testing::makeNrrdBytes(8);
  testing::writeFile(inbox / "bag-0417.nrrd", scan);
  listTwice();
  ASSERT_TRUE(testing::waitUntil([&] { return bags("queued").size() == 1; }, 10s));
  const std::int64_t first = bags("queued")[0]["id"];

  // The same bytes under another name: a rejected bag that names the first, and the queue unchanged.
  testing::writeFile(inbox / "bag-0417-copy.nrrd", scan);
  listTwice();
  ASSERT_TRUE(testing::waitUntil([&] { return bags("rejected").size() == 1; }, 10s));
  const json copy = bags("rejected")[0];
  EXPECT_EQ(copy["fileName"], "bag-0417-copy.nrrd");
  const std::string reason = copy["rejectReason"];
  EXPECT_NE(reason.find("byte-identical scan is bag " + std::to_string(first) + " already (bag-0417.nrrd, queued"),
            std::string::npos)
      << reason;
  EXPECT_EQ(bags("queued").size(), 1u);
  listTwice();
  EXPECT_EQ(bags("rejected").size(), 1u) << "the copy is taken once";

  // The same bytes uploaded: 409, naming the bag; no bag and no file are left of it.
  const auto before = std::distance(fs::directory_iterator(c.screening.uploadDir), fs::directory_iterator());
  const auto again = httpRequest(port, "POST", "/api/v1/bags?format=nrrd", scan, "application/octet-stream", scanner);
  EXPECT_EQ(again.status, 409u) << again.body;
  EXPECT_EQ(json::parse(again.body)["error"]["code"], "duplicate_bag");
  EXPECT_NE(again.body.find("bag " + std::to_string(first) + " already"), std::string::npos) << again.body;
  EXPECT_EQ(std::distance(fs::directory_iterator(c.screening.uploadDir), fs::directory_iterator()), before);
  EXPECT_EQ(bags("queued").size(), 1u);
  EXPECT_EQ(bags("rejected").size(), 1u);

  // Decided, the scan stays screened: an upload of it is still refused; another scan is taken.
  const Headers sam = as("sam", "screener");
  const auto next = json::parse(httpRequest(port, "POST", "/api/v1/bags/next", "{}", "application/json", sam).body);
  const json view{{"volume", next["volume"]}, {"width", 32}, {"height", 24},
                  {"camera", {{"eye", {4, -40, 4}}, {"center", {4, 4, 4}}}}};
  ASSERT_EQ(httpRequest(port, "POST", "/api/v1/render", view.dump(), "application/json", sam).status, 200u);
  ASSERT_EQ(httpRequest(port, "POST", "/api/v1/bags/" + std::to_string(first) + "/decision",
                        json{{"leaseToken", next["lease"]["token"]}, {"verdict", "clear"}}.dump(), "application/json",
                        sam)
                .status,
            200u);
  const auto decided = httpRequest(port, "POST", "/api/v1/bags?format=nrrd", scan, "application/octet-stream", scanner);
  EXPECT_EQ(decided.status, 409u);
  EXPECT_NE(decided.body.find("decided clear"), std::string::npos) << decided.body;
  EXPECT_EQ(httpRequest(port, "POST", "/api/v1/bags?format=nrrd", testing::makeNrrdBytes(9), "application/octet-stream",
                        scanner)
                .status,
            201u);
  const auto verified = screening.store().verifyAudit();
  EXPECT_TRUE(verified.ok) << verified.reason;
  EXPECT_EQ(server.metrics().screening.rejected("intake"), 1u) << "the copy counts as a scan rejected at intake";
}

}  // namespace
}  // namespace unveil::server
