// `unveil audit verify`, `head` and `export` through the built executable, on SQLite and PostgreSQL stores.
#include <gtest/gtest.h>
#include <poll.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "screening/audit_chain.h"
#include "screening/sqlite_store.h"
#include "screening/store_factory.h"
#include "tests/screening/store_test_util.h"

extern char** environ;

namespace unveil::screening::testing {
namespace {

namespace fs = std::filesystem;

struct Ran {
  int exitCode = -1;
  std::string out;
  std::string err;
};

// Runs the executable with its output captured; extraEnv entries ("NAME=value") replace inherited ones.
Ran runUnveil(std::vector<std::string> args, const std::vector<std::string>& extraEnv = {}) {
  args.insert(args.begin(), {UNVEIL_EXECUTABLE, "audit"});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> envText;
  for (char** e = environ; *e; ++e) {
    const std::string entry = *e;
    bool replaced = false;
    for (const auto& x : extraEnv)
      replaced = replaced || entry.substr(0, entry.find('=') + 1) == x.substr(0, x.find('=') + 1);
    if (!replaced) envText.push_back(entry);
  }
  for (const auto& x : extraEnv) {
    if (x.back() != '=') envText.push_back(x);  // "NAME=" unsets
  }
  std::vector<char*> env;
  for (auto& e : envText) env.push_back(e.data());
  env.push_back(nullptr);
  int out[2];
  int err[2];
  EXPECT_EQ(pipe(out), 0);
  EXPECT_EQ(pipe(err), 0);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, out[1], 1);
  posix_spawn_file_actions_adddup2(&actions, err[1], 2);
  posix_spawn_file_actions_addclose(&actions, out[0]);
  posix_spawn_file_actions_addclose(&actions, err[0]);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, UNVEIL_EXECUTABLE, &actions, nullptr, argv.data(), env.data());
  posix_spawn_file_actions_destroy(&actions);
  close(out[1]);
  close(err[1]);
  Ran ran;
  if (rc != 0) {
    ADD_FAILURE() << "cannot start " << UNVEIL_EXECUTABLE;
    close(out[0]);
    close(err[0]);
    return ran;
  }
  pollfd fds[2] = {{out[0], POLLIN, 0}, {err[0], POLLIN, 0}};
  int open = 2;
  while (open > 0) {
    if (poll(fds, 2, 60'000) <= 0) break;
    for (int i = 0; i < 2; ++i) {
      if (fds[i].fd < 0 || !(fds[i].revents & (POLLIN | POLLHUP))) continue;
      char buffer[4096];
      const ssize_t n = read(fds[i].fd, buffer, sizeof buffer);
      if (n <= 0) {
        close(fds[i].fd);
        fds[i].fd = -1;
        --open;
        continue;
      }
      (i == 0 ? ran.out : ran.err).append(buffer, static_cast<std::size_t>(n));
    }
  }
  int status = 0;
  waitpid(pid, &status, 0);
  ran.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return ran;
}

class AuditCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    folder_ = fs::path(::testing::TempDir()) / ("unveil-audit-cli-" + std::to_string(::getpid()));
    fs::remove_all(folder_);
    stateDir_ = folder_ / "state";
  }
  void TearDown() override { fs::remove_all(folder_); }

  // Two screeners, three bags, one still frame: 10 records.
  static void fill(ScreeningStore& store) {
    for (int i = 0; i < 3; ++i) store.addBag(newBag("cli-" + std::to_string(i)), systemActor(), kT0 + i);
    const auto a = store.claimNext(screener("alice"), 1, kLeaseMs, kT0 + 86'400'000);  // the next day
    store.decide(a->bag.id, screener("alice"), a->lease.token, Verdict::kClear, {}, kT0 + 86'400'500);
    const auto b = store.claimNext(screener("bob"), 1, kLeaseMs, kT0 + 86'401'000);
    store.decide(b->bag.id, screener("bob"), b->lease.token, Verdict::kSuspect, {mark(1, 2, 3, MarkLabel::kGun)},
                 kT0 + 86'402'000);
    store.appendAudit({screener("bob"), b->bag.id, "frame.still", {{"pixelSha256", std::string(64, 'c')}}},
                      kT0 + 86'402'001);
    const auto c = store.claimNext(screener("alice"), 1, kLeaseMs, kT0 + 86'403'000);
    store.release(c->bag.id, screener("alice"), c->lease.token, kT0 + 86'403'100);
  }

  fs::path folder_;
  fs::path stateDir_;
};

TEST_F(AuditCommandTest, VerifyAnswersZeroForAnIntactChainAndNamesTheFirstBadRecord) {
  {
    SqliteStore store(stateDir_ / kSqliteStoreFileName);
    fill(store);
  }
  const Ran ok = runUnveil({"verify", "--state-dir", stateDir_.string()});
  EXPECT_EQ(ok.exitCode, 0) << ok.out << ok.err;
  EXPECT_NE(ok.out.find("verified: 10 records, head seq 10"), std::string::npos) << ok.out;

  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((stateDir_ / kSqliteStoreFileName).c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "DROP TRIGGER audit_no_update; UPDATE audit SET user_name = 'carol' WHERE seq = 5",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  const Ran bad = runUnveil({"verify", "--store", "sqlite:" + (stateDir_ / kSqliteStoreFileName).string()});
  EXPECT_EQ(bad.exitCode, 1) << bad.out << bad.err;
  EXPECT_NE(bad.out.find("BROKEN at record 5"), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("\"user\":\"carol\""), std::string::npos) << "the bad record is printed: " << bad.out;
  EXPECT_NE(bad.out.find("4 records verified"), std::string::npos) << bad.out;
}

TEST_F(AuditCommandTest, VerifyNamesTheFirstRowThatDiffersFromTheChain) {
  {
    SqliteStore store(stateDir_ / kSqliteStoreFileName);
    fill(store);
  }
  const Ran ok = runUnveil({"verify", "--state-dir", stateDir_.string()});
  EXPECT_EQ(ok.exitCode, 0) << ok.out << ok.err;
  EXPECT_NE(ok.out.find("tables verified: 3 bags, 2 decisions, 1 marks"), std::string::npos) << ok.out;

  // bob's suspect (decision 2, record 7) turned clear, with the triggers out of the way.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((stateDir_ / kSqliteStoreFileName).c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "DROP TRIGGER decisions_no_update; UPDATE decisions SET verdict = 'clear' WHERE id = 2",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  const Ran bad = runUnveil({"verify", "--state-dir", stateDir_.string()});
  EXPECT_EQ(bad.exitCode, 1) << bad.out << bad.err;
  EXPECT_NE(bad.out.find("tables DIFFER from the chain at decisions row id 2, column verdict"), std::string::npos)
      << bad.out;
  EXPECT_NE(bad.out.find("in the table: \"clear\""), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("in the chain: \"suspect\" (record 7)"), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("record as stored: {\"seq\":7,"), std::string::npos) << bad.out;
}

TEST_F(AuditCommandTest, HeadPrintsWhatALaterVerifyChecksAgainst) {
  {
    SqliteStore store(stateDir_ / kSqliteStoreFileName);
    fill(store);
  }
  const Ran head = runUnveil({"head", "--state-dir", stateDir_.string(), "--json"});
  ASSERT_EQ(head.exitCode, 0) << head.err;
  const auto j = nlohmann::json::parse(head.out);
  EXPECT_EQ(j.at("seq"), 10);
  EXPECT_EQ(j.at("timeMs"), kT0 + 86'403'100);
  EXPECT_EQ(j.at("time"), formatUtcMs(kT0 + 86'403'100));
  const std::string hash = j.at("hash");
  const Ran line = runUnveil({"head", "--state-dir", stateDir_.string()});
  EXPECT_NE(line.out.find("audit head 10:" + hash), std::string::npos) << line.out;

  const Ran kept = runUnveil({"verify", "--state-dir", stateDir_.string(), "--kept-head", "10:" + hash});
  EXPECT_EQ(kept.exitCode, 0) << kept.out;
  EXPECT_NE(kept.out.find("kept head found: record 10"), std::string::npos) << kept.out;
  const Ran other = runUnveil({"verify", "--state-dir", stateDir_.string(), "--kept-head", "9:" + hash});
  EXPECT_EQ(other.exitCode, 1) << other.out;
  EXPECT_NE(other.out.find("kept head DIFFERS"), std::string::npos) << other.out;
  const Ran later = runUnveil({"verify", "--state-dir", stateDir_.string(), "--kept-head", "11:" + hash});
  EXPECT_EQ(later.exitCode, 1) << later.out;
  EXPECT_NE(later.out.find("kept head NOT FOUND"), std::string::npos) << later.out;
  for (const std::string& bad :
       std::vector<std::string>{"10", "10:" + hash.substr(1), "x:" + hash, "0:" + hash, "10:" + std::string(64, 'G')}) {
    const Ran ran = runUnveil({"verify", "--state-dir", stateDir_.string(), "--kept-head", bad});
    EXPECT_EQ(ran.exitCode, 2) << bad << ": " << ran.err;
  }
}

TEST_F(AuditCommandTest, ExportWritesTheFilteredRecordsAsJsonLines) {
  {
    SqliteStore store(stateDir_ / kSqliteStoreFileName);
    fill(store);
  }
  const fs::path all = folder_ / "all.jsonl";
  const Ran ran = runUnveil({"export", "--state-dir", stateDir_.string(), "--out", all.string()});
  ASSERT_EQ(ran.exitCode, 0) << ran.err;
  EXPECT_NE(ran.err.find("10 records"), std::string::npos) << ran.err;
  std::ifstream in(all);
  std::string line;
  std::vector<nlohmann::json> lines;
  while (std::getline(in, line)) lines.push_back(nlohmann::json::parse(line));
  ASSERT_EQ(lines.size(), 10u);
  for (std::size_t i = 0; i < lines.size(); ++i) EXPECT_EQ(lines[i].at("seq"), i + 1);
  EXPECT_EQ(lines[6].at("action"), "bag.decided");
  EXPECT_EQ(lines[6].at("payload").at("marks").at(0).at("label"), "gun");
  for (const auto& entry : fs::directory_iterator(folder_)) {
    EXPECT_EQ(entry.path().string().find(".part-"), std::string::npos) << "no temporary file left";
  }

  // bob's records on the second day, to standard output; and bag 2 alone.
  const Ran bob = runUnveil({"export", "--state-dir", stateDir_.string(), "--user", "bob", "--from",
                             formatUtcMs(kT0 + 86'400'000), "--to", std::to_string(kT0 + 86'402'001), "--out", "-"});
  ASSERT_EQ(bob.exitCode, 0) << bob.err;
  std::istringstream bobLines(bob.out);
  std::vector<std::string> actions;
  while (std::getline(bobLines, line)) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j.at("user"), "bob");
    actions.push_back(j.at("action"));
  }
  EXPECT_EQ(actions, (std::vector<std::string>{"bag.assigned", "bag.decided"}));
  const Ran bag = runUnveil({"export", "--state-dir", stateDir_.string(), "--bag", "2", "--out", "-"});
  ASSERT_EQ(bag.exitCode, 0) << bag.err;
  std::istringstream bagLines(bag.out);
  int count = 0;
  while (std::getline(bagLines, line)) {
    EXPECT_EQ(nlohmann::json::parse(line).at("bag"), 2);
    ++count;
  }
  EXPECT_EQ(count, 4);  // added, assigned, decided, still frame
  const Ran day = runUnveil({"export", "--state-dir", stateDir_.string(), "--to", "2025-12-07", "--out", "-"});
  ASSERT_EQ(day.exitCode, 0) << day.err;
  EXPECT_NE(day.err.find("3 records"), std::string::npos) << "only the three bag.added records: " << day.err;
}

TEST_F(AuditCommandTest, ADefaultStateFolderAndAMissingStore) {
  const fs::path home = folder_ / "home";
  {
    SqliteStore store(home / ".local" / "state" / "unveil" / kSqliteStoreFileName);
    fill(store);
  }
  const Ran ok = runUnveil({"verify"}, {"HOME=" + home.string(), "XDG_STATE_HOME="});
  EXPECT_EQ(ok.exitCode, 0) << ok.out << ok.err;
  const Ran missing = runUnveil({"verify", "--state-dir", (folder_ / "nothing").string()});
  EXPECT_EQ(missing.exitCode, 1);
  EXPECT_NE(missing.err.find("no screening store"), std::string::npos) << missing.err;
  EXPECT_FALSE(fs::exists(folder_ / "nothing")) << "verify never creates a store";
  std::ofstream(folder_ / "notes.txt") << "not a store";
  const Ran foreign = runUnveil({"verify", "--store", "sqlite:" + (folder_ / "notes.txt").string()});
  EXPECT_EQ(foreign.exitCode, 1);
  EXPECT_NE(foreign.err.find("not a screening store"), std::string::npos) << foreign.err;
}

TEST_F(AuditCommandTest, BadOptionsExitTwo) {
  {
    SqliteStore store(stateDir_ / kSqliteStoreFileName);
    fill(store);
  }
  const std::string dir = stateDir_.string();
  for (const auto& args : std::vector<std::vector<std::string>>{
           {},
           {"rewrite"},
           {"verify", "--frobnicate"},
           {"verify", "--state-dir", dir, "--store", "sqlite:/x"},
           {"verify", "--store", "mysql://db"},
           {"export", "--state-dir", dir},
           {"export", "--state-dir", dir, "--out", "-", "--from", "yesterday"},
           {"export", "--state-dir", dir, "--out", "-", "--to", "2025-02-29"},
           {"export", "--state-dir", dir, "--out", "-", "--from", "2025-12-06T25:00:00Z"},
           {"export", "--state-dir", dir, "--out", "-", "--bag", "x7"},
           {"export", "--state-dir", dir, "--out", "-", "--bag", "0"},
       }) {
    std::string joined;
    for (const auto& a : args) joined += a + " ";
    const Ran ran = runUnveil(args);
    EXPECT_EQ(ran.exitCode, 2) << joined << "\n" << ran.err;
    EXPECT_NE(ran.err.find("usage: unveil audit"), std::string::npos) << joined << "\n" << ran.err;
  }
  const Ran help = runUnveil({"--help"});
  EXPECT_EQ(help.exitCode, 0);
  EXPECT_NE(help.out.find("unveil audit verify"), std::string::npos);
}

TEST_F(AuditCommandTest, VerifiesAndExportsAPostgresStore) {
  std::string conninfo;
  try {
    conninfo = sharedPostgres().createDatabase("audit_cli_" + std::to_string(::getpid()));
  } catch (const std::exception& e) {
    GTEST_FAIL() << "the PostgreSQL tests need a PostgreSQL server: " << e.what();
  }
  fill(*openStore(conninfo));
  const Ran ok = runUnveil({"verify", "--store", conninfo});
  EXPECT_EQ(ok.exitCode, 0) << ok.out << ok.err;
  EXPECT_NE(ok.out.find("verified: 10 records"), std::string::npos) << ok.out;
  const Ran exported = runUnveil({"export", "--store", conninfo, "--user", "alice", "--out", "-"});
  ASSERT_EQ(exported.exitCode, 0) << exported.err;
  EXPECT_NE(exported.err.find("4 records"), std::string::npos) << exported.err;
  sharedPostgres().exec("audit_cli_" + std::to_string(::getpid()),
                        "ALTER TABLE audit DISABLE TRIGGER USER; DELETE FROM audit WHERE seq = 10");
  const Ran bad = runUnveil({"verify", "--store", conninfo});
  EXPECT_EQ(bad.exitCode, 1);
  EXPECT_NE(bad.out.find("BROKEN at record 10"), std::string::npos) << bad.out;
}

}  // namespace
}  // namespace unveil::screening::testing
