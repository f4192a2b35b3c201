// The audit trail at the server: a store whose chain or tables do not verify is refused at start (SQLite and
// PostgreSQL) or, with allowBrokenAudit, opened read-only and said so on /api/v1/health; the head route for
// supervisors; sign-in records appended by the audit writer, escaped, bounded, never blocking.
#include <gtest/gtest.h>

#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <regex>
#include <thread>

#include "screening/store_factory.h"
#include "server/server.h"
#include "server_test_util.h"
#include "session/screening_service.h"
#include "test_client.h"
#include "tests/screening/temp_postgres.h"

extern char** environ;

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::as;
using testing::Headers;
namespace fs = std::filesystem;

constexpr screening::TimeMs kT0 = 1'765'000'000'000;

// One bag suspect at level 1 (a mark), clear at level 2; a second bag queued.
void screenOneBag(screening::ScreeningStore& store) {
  const screening::Actor loader{"loader", screening::Role::kSystem};
  for (const char* name : {"/scans/a.nrrd", "/scans/b.nrrd"}) {
    screening::NewBag bag;
    bag.filePath = name;
    bag.format = "nrrd";
    store.addBag(bag, loader, kT0);
  }
  const screening::Actor sam{"sam", screening::Role::kScreener};
  const auto first = store.claimNext(sam, 1, 60'000, kT0 + 10);
  screening::Mark mark;
  mark.pointMm = {10.5, 20.25, 30};
  mark.label = screening::MarkLabel::kKnife;
  store.decide(first->bag.id, sam, first->lease.token, screening::Verdict::kSuspect, {mark}, kT0 + 20);
  const screening::Actor sue{"sue", screening::Role::kSupervisor};
  const auto second = store.claimNext(sue, 2, 60'000, kT0 + 30);
  store.decide(second->bag.id, sue, second->lease.token, screening::Verdict::kClear, {}, kT0 + 40);
}

void sqliteExec(const fs::path& file, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(file.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  const std::string message = error ? error : "";
  sqlite3_free(error);
  sqlite3_close(db);
  ASSERT_EQ(rc, SQLITE_OK) << message;
}

// `unveil serve` as a process, its standard output and error read together.
class ServeProcess {
 public:
  explicit ServeProcess(std::vector<std::string> args) {
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], 1);
    posix_spawn_file_actions_adddup2(&actions, out[1], 2);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    args.insert(args.begin(), {UNVEIL_EXECUTABLE, "serve"});
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int rc = posix_spawn(&pid_, UNVEIL_EXECUTABLE, &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    fd_ = out[0];
    if (rc != 0) throw std::runtime_error("cannot start " UNVEIL_EXECUTABLE);
  }
  ~ServeProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    close(fd_);
  }
  // Reads until the pattern's first group matches (returned) or the output ends.
  std::optional<std::string> waitFor(const std::regex& pattern) {
    for (;;) {
      std::smatch match;
      if (std::regex_search(output_, match, pattern)) return match[1].str();
      if (!readSome()) return std::nullopt;
    }
  }
  int exitCode() {
    while (readSome()) {
    }
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  const std::string& output() const { return output_; }

 private:
  bool readSome() {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, 60'000) <= 0) return false;
    char buffer[4096];
    const ssize_t n = read(fd_, buffer, sizeof buffer);
    if (n <= 0) return false;
    output_.append(buffer, static_cast<std::size_t>(n));
    return true;
  }

  pid_t pid_ = -1;
  int fd_ = -1;
  std::string output_;
};

class ScreeningAuditTest : public ::testing::Test {
 protected:
  ScreeningAuditTest() : dir_("screening-audit") {}

  fs::path storeFile() const { return dir_.path() / "state" / "screening.db"; }
  ServerConfig config(const std::string& storeSpec = {}) {
    ServerConfig c = testing::smallServerConfig();
    c.demoSize = 0;
    c.access.mode = AuthMode::kProxy;
    c.access.trustedProxies = {parseNetwork("127.0.0.0/8")};
    c.screening.storeSpec = storeSpec.empty() ? "sqlite:" + storeFile().string() : storeSpec;
    c.screening.uploadDir = dir_.path() / "state" / "bags";
    c.screening.inboxPoll = std::chrono::hours(1);
    c.screening.sweepInterval = std::chrono::hours(1);
    return c;
  }
  void start(ServerConfig c) {
    server_ = std::make_unique<Server>(std::move(c));
    server_->start();
  }
  // The StoreError that starting with this configuration throws ("" when it starts).
  std::string startError(ServerConfig c) {
    try {
      start(std::move(c));
    } catch (const screening::StoreError& e) {
      EXPECT_EQ(e.code(), screening::StoreErrorCode::kStoreCorrupt) << e.what();
      server_.reset();
      return e.what();
    }
    return {};
  }
  session::ScreeningService& screening() { return *server_->screening(); }
  testing::HttpResult call(const std::string& method, const std::string& target, const Headers& who,
                           const std::string& body = {}) {
    return httpRequest(server_->port(), method, target, body, "application/json", who);
  }
  std::vector<screening::AuditRecord> records(const std::string& action) {
    std::vector<screening::AuditRecord> out;
    screening::AuditFilter filter;
    filter.limit = screening::kMaxPageLimit;
    for (;;) {
      const auto page = screening().store().listAudit(filter);
      for (const auto& r : page) {
        if (r.action == action) out.push_back(r);
      }
      if (static_cast<int>(page.size()) < filter.limit) return out;
      filter.afterSeq = page.back().seq;
    }
  }

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
};

TEST_F(ScreeningAuditTest, AChangedFinalVerdictIsRefusedAtStartOrOpenedReadOnly) {
  screenOneBag(*screening::openStore("sqlite:" + storeFile().string()));
  start(config());
  EXPECT_TRUE(screening().auditAtStart().verified);
  EXPECT_EQ(json::parse(call("GET", "/api/v1/health", {}).body)["audit"],
            (json{{"verified", true}, {"readOnly", false}}));
  server_.reset();

  // Bags have no trigger: the final verdict is changed in place.
  sqliteExec(storeFile(), "UPDATE bags SET final_verdict = 'suspect' WHERE id = 1");
  const std::string refused = startError(config());
  EXPECT_NE(refused.find("does not verify: bags row id 1, column final_verdict: the table holds \"suspect\", the "
                         "chain holds \"clear\""),
            std::string::npos)
      << refused;
  EXPECT_NE(refused.find("--allow-broken-audit"), std::string::npos) << refused;

  ServerConfig c = config();
  c.screening.allowBrokenAudit = true;
  start(c);
  ASSERT_TRUE(screening().readOnly());
  const screening::AuditHead before = screening().store().auditHead();
  const testing::HttpResult health = call("GET", "/api/v1/health", {});
  EXPECT_EQ(health.status, 200u);
  EXPECT_EQ(json::parse(health.body)["audit"], (json{{"verified", false}, {"readOnly", true}}));
  EXPECT_EQ(health.body.find("final_verdict"), std::string::npos) << "the reason is for supervisors only";
  const testing::HttpResult head = call("GET", "/api/v1/audit/head", as("sue", "supervisor"));
  ASSERT_EQ(head.status, 200u) << head.body;
  EXPECT_NE(json::parse(head.body)["atStart"]["reason"].get<std::string>().find("final_verdict"), std::string::npos);
  // Reads answer; every change is refused, and nothing reaches the store.
  EXPECT_EQ(call("GET", "/api/v1/bags", as("sam", "screener")).status, 200u);
  const testing::HttpResult next = call("POST", "/api/v1/bags/next", as("sam", "screener"));
  EXPECT_EQ(next.status, 503u) << next.body;
  EXPECT_EQ(json::parse(next.body)["error"]["code"], "store_read_only");
  EXPECT_EQ(call("POST", "/api/v1/bags?format=nrrd", as("scanner", "automation"), testing::makeNrrdBytes(8)).status,
            415u) << "not octet-stream: refused before the store";
  const auto upload = httpRequest(server_->port(), "POST", "/api/v1/bags?format=nrrd", testing::makeNrrdBytes(8),
                                  "application/octet-stream", as("scanner", "automation"));
  EXPECT_EQ(upload.status, 503u) << upload.body;
  EXPECT_FALSE(screening().recordAccess({true, session::SignInMethod::kProxy,
                                         session::Identity{"sam", session::Role::kScreener}, "", "127.0.0.1", ""}));
  screening().flushAudit();
  const screening::AuditHead after = screening().store().auditHead();
  EXPECT_EQ(after.seq, before.seq);
  EXPECT_EQ(after.hash, before.hash);
}

TEST_F(ScreeningAuditTest, UnveilServeRefusesATamperedStoreAndLeavesItAlone) {
  screenOneBag(*screening::openStore("sqlite:" + storeFile().string()));
  sqliteExec(storeFile(), "DROP TRIGGER marks_no_update; UPDATE marks SET z_mm = 31");
  const auto bytes = [&] { return testing::readFile(storeFile()); };
  const std::string before = bytes();
  const std::vector<std::string> args{"--port", "0", "--backend", "cpu", "--cpu-threads", "1", "--demo-size", "0",
                                      "--state-dir", (dir_.path() / "state").string()};
  ServeProcess refused(args);
  EXPECT_EQ(refused.exitCode(), 1) << refused.output();
  EXPECT_NE(refused.output().find("cannot open the screening store (store_corrupt)"), std::string::npos)
      << refused.output();
  EXPECT_NE(
      refused.output().find("marks row decision_id 1, idx 0, column z_mm: the table holds 31, the chain holds 30"),
      std::string::npos)
      << refused.output();
  EXPECT_EQ(refused.output().find("unveil: serving"), std::string::npos);
  EXPECT_EQ(bytes(), before) << "the store was changed";

  std::vector<std::string> allowed = args;
  allowed.push_back("--allow-broken-audit");
  ServeProcess readOnly(allowed);
  const auto port = readOnly.waitFor(std::regex(R"(unveil: serving http://127\.0\.0\.1:(\d+)/)"));
  ASSERT_TRUE(port) << readOnly.output();
  EXPECT_NE(readOnly.output().find("AUDIT TRAIL BROKEN"), std::string::npos) << readOnly.output();
  const auto health = httpRequest(static_cast<std::uint16_t>(std::stoi(*port)), "GET", "/api/v1/health");
  EXPECT_EQ(json::parse(health.body)["audit"]["readOnly"], true) << health.body;
}

TEST_F(ScreeningAuditTest, ADeletedRecordOnPostgresIsRefusedAtStart) {
  std::unique_ptr<unveil::testing::TempPostgres> postgres;
  std::string conninfo;
  try {
    postgres = std::make_unique<unveil::testing::TempPostgres>();
    conninfo = postgres->createDatabase("audit_start");
  } catch (const std::exception& e) {
    GTEST_FAIL() << "this test needs a PostgreSQL server: " << e.what();
  }
  screenOneBag(*screening::openStore(conninfo));
  postgres->exec("audit_start", "ALTER TABLE audit DISABLE TRIGGER USER; DELETE FROM audit WHERE seq = 4");
  const std::string chain = startError(config(conninfo));
  EXPECT_NE(chain.find("record 4 is missing"), std::string::npos) << chain;
  const std::string second = postgres->createDatabase("audit_start_2");
  screenOneBag(*screening::openStore(second));
  postgres->exec("audit_start_2", "ALTER TABLE marks DISABLE TRIGGER USER; UPDATE marks SET x_mm = 11.5");
  const std::string marks = startError(config(second));
  EXPECT_NE(marks.find("marks row decision_id 1, idx 0, column x_mm: the table holds 11.5, the chain holds 10.5"),
            std::string::npos)
      << marks;
}

TEST_F(ScreeningAuditTest, SupervisorsReadTheHeadAsStoredNow) {
  start(config());
  const Headers sue = as("sue", "supervisor");
  json head = json::parse(call("GET", "/api/v1/audit/head", sue).body);
  EXPECT_EQ(head["seq"], 0);
  EXPECT_EQ(head["timeMs"], nullptr);
  EXPECT_EQ(head["atStart"]["verified"], true);
  const auto upload = httpRequest(server_->port(), "POST", "/api/v1/bags?format=nrrd", testing::makeNrrdBytes(8),
                                  "application/octet-stream", as("scanner", "automation"));
  ASSERT_EQ(upload.status, 201u) << upload.body;
  head = json::parse(call("GET", "/api/v1/audit/head", as("root", "admin")).body);
  const screening::AuditHead stored = screening().store().auditHead();
  EXPECT_EQ(head["seq"], stored.seq);
  EXPECT_EQ(head["seq"], 1);
  EXPECT_EQ(head["hash"], stored.hash);
  EXPECT_EQ(head["timeMs"], *stored.timeMs);
  EXPECT_EQ(head["atStart"]["headSeq"], 0) << "what the start found, not the head now";
  for (const char* role : {"screener", "automation"}) {
    const auto refused = call("GET", "/api/v1/audit/head", as("x", role));
    EXPECT_EQ(refused.status, 403u) << role;
  }
}

TEST_F(ScreeningAuditTest, SignInsAreRecordedEscapedAndBounded) {
  start(config());
  using session::SignInMethod;
  EXPECT_TRUE(screening().recordAccess(
      {true, SignInMethod::kToken, session::Identity{"sam", session::Role::kScreener}, "k3J9abc", "10.0.0.7", ""}));
  EXPECT_TRUE(screening().recordAccess({false, SignInMethod::kLogin, std::nullopt,
                                        "eve\n2026-12-24 info forged \xff" + std::string(10'000, 'x'),
                                        "10.0.0.8", "wrong secret"}));
  EXPECT_TRUE(screening().recordAccess({false, SignInMethod::kProxy, std::nullopt, "", "10.0.0.9", ""}));
  screening().flushAudit();
  const auto signIns = records("access.sign_in");
  ASSERT_EQ(signIns.size(), 3u);
  EXPECT_EQ(signIns[0].user, "sam");
  EXPECT_EQ(signIns[0].role, "screener");
  EXPECT_EQ(json::parse(signIns[0].payload),
            (json{{"outcome", "success"}, {"method", "token"}, {"source", "10.0.0.7"}, {"claimed", "k3J9abc"},
                  {"user", "sam"}, {"role", "screener"}}));
  EXPECT_EQ(signIns[1].user, "unveil");
  EXPECT_EQ(signIns[1].role, "system");
  const json failed = json::parse(signIns[1].payload);
  EXPECT_EQ(failed["outcome"], "failure");
  EXPECT_EQ(failed["method"], "login");
  EXPECT_EQ(failed["reason"], "wrong secret");
  const std::string claimed = failed["claimed"];
  EXPECT_EQ(claimed.rfind("eve\\x0a2026-12-24 info forged \\xffxxx", 0), 0u) << claimed;
  EXPECT_LE(claimed.size(), 256u);
  EXPECT_EQ(json::parse(signIns[2].payload)["method"], "proxy");
  EXPECT_EQ(json::parse(signIns[2].payload)["reason"], "not given");
  EXPECT_FALSE(json::parse(signIns[2].payload).contains("claimed"));
  EXPECT_TRUE(screening().store().verifyAudit().ok);

  // A flood from several threads: what is not queued is counted, and one access.dropped record says how many.
  constexpr int kThreads = 4;
  constexpr int kEach = 2'000;
  std::atomic<int> queued{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kEach; ++i) {
        queued += screening().recordAccess(
            {false, SignInMethod::kToken, std::nullopt, "t" + std::to_string(t), "10.1.0.1", "wrong secret"});
      }
    });
  }
  for (auto& thread : threads) thread.join();
  screening().flushAudit();
  ASSERT_TRUE(testing::waitUntil(
      [&] {
        std::int64_t dropped = 0;
        for (const auto& r : records("access.dropped")) dropped += json::parse(r.payload)["count"].get<std::int64_t>();
        return static_cast<int>(records("access.sign_in").size()) == 3 + queued &&
               dropped == kThreads * kEach - queued;
      },
      30s))
      << queued << " queued of " << kThreads * kEach;
  screening().stop();
  EXPECT_FALSE(screening().recordAccess({true, SignInMethod::kCookie,
                                         session::Identity{"sam", session::Role::kScreener}, "", "10.0.0.7", ""}));
}

}  // namespace
}  // namespace unveil::server
