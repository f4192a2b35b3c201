// `unveil serve` with its screening store as a process: kill -9 while screeners work loses no decision and no
// audit record, held bags return to the queue after their lease, the chain verifies; a damaged store is refused;
// two servers on one PostgreSQL with one inbox take each scan once and never give one bag to two screeners;
// SIGTERM while a 2 GiB scan is being loaded ahead ends the server within its shutdown grace.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <map>
#include <set>
#include <fstream>
#include <mutex>
#include <optional>
#include <regex>
#include <thread>

#include "screening/store_factory.h"
#include "server_test_util.h"
#include "tests/screening/temp_postgres.h"
#include "test_client.h"

extern char** environ;

namespace unveil::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using testing::httpRequest;
using testing::as;
using testing::Headers;
namespace fs = std::filesystem;

// A child process of the unveil executable with its standard output and error collected.
class Child {
 public:
  explicit Child(std::vector<std::string> args) {
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], 1);
    posix_spawn_file_actions_adddup2(&actions, out[1], 2);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    args.insert(args.begin(), UNVEIL_EXECUTABLE);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (posix_spawn(&pid_, UNVEIL_EXECUTABLE, &actions, nullptr, argv.data(), environ) != 0) {
      throw std::runtime_error("cannot start " UNVEIL_EXECUTABLE);
    }
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    fd_ = out[0];
  }
  ~Child() {
    if (!exited_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    close(fd_);
  }
  // Reads output until the pattern matches it (its first group returned) or the output ends or the time passes.
  std::optional<std::string> waitFor(const std::regex& pattern, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      std::smatch match;
      if (std::regex_search(output_, match, pattern)) return match.size() > 1 ? match[1].str() : match[0].str();
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0 || !readSome(static_cast<int>(left.count()))) return std::nullopt;
    }
  }
  // The exit status (or 128 + signal), reading the output to its end.
  int wait() {
    while (readSome(60'000)) {
    }
    int status = 0;
    waitpid(pid_, &status, 0);
    exited_ = true;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  void signal(int number) { kill(pid_, number); }
  pid_t pid() const { return pid_; }
  const std::string& output() const { return output_; }

 private:
  bool readSome(int timeoutMs) {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, timeoutMs) <= 0) return false;
    char buffer[4096];
    const ssize_t n = read(fd_, buffer, sizeof buffer);
    if (n <= 0) return false;
    output_.append(buffer, static_cast<std::size_t>(n));
    return true;
  }

  pid_t pid_ = -1;
  int fd_ = -1;
  bool exited_ = false;
  std::string output_;
};

// The inbox's scans are one small scan under many names: --allow-copies screens each.
std::vector<std::string> serveArgs(const fs::path& state, const fs::path& inbox) {
  return {"serve", "--port", "0", "--backend", "cpu", "--cpu-threads", "2", "--demo-size", "0", "--log-level", "warn",
          "--state-dir", state.string(), "--inbox", inbox.string(), "--lease-s", "2", "--auth", "proxy",
          "--trusted-proxy", "127.0.0.1", "--allow-copies"};
}

std::uint16_t servingPort(Child& child) {
  const auto port = child.waitFor(std::regex(R"(unveil: serving http://127\.0\.0\.1:(\d+)/)"), 60s);
  if (!port) throw std::runtime_error("the server did not start:\n" + child.output());
  return static_cast<std::uint16_t>(std::stoi(*port));
}

json getJson(std::uint16_t port, const std::string& target, const Headers& who) {
  const auto r = httpRequest(port, "GET", target, {}, "application/json", who);
  if (r.status != 200) throw std::runtime_error(target + ": " + std::to_string(r.status) + " " + r.body);
  return json::parse(r.body);
}

TEST(ScreeningServeTest, KillNineWhileScreenersWorkLosesNothing) {
  constexpr int kBags = 40;
  constexpr int kWorkers = 4;
  constexpr int kDecisionsBeforeKill = 12;
  testing::TempDir dir("screening-kill");
  const fs::path state = dir.path() / "state";
  const fs::path inbox = dir.path() / "inbox";
  fs::create_directories(inbox);
  for (int i = 0; i < kBags; ++i) testing::writeFile(inbox / ("bag" + std::to_string(i) + ".nrrd"), testing::makeNrrdBytes(8));

  struct Reported {
    std::int64_t bag;
    std::int64_t decision;
  };
  std::mutex mutex;
  std::vector<Reported> reported;
  std::int64_t heldBag = 0;
  {
    Child server(serveArgs(state, inbox));
    const std::uint16_t port = servingPort(server);
    ASSERT_TRUE(testing::waitUntil(
        // Each scan is decoded in the decode child at intake: slow under the sanitizers on a busy machine.
        [&] { return getJson(port, "/api/v1/bags", as("w", "screener"))["queues"]["level1"]["queued"] == kBags; }, 180s))
        << server.output();
    std::atomic<bool> stop{false};
    std::vector<std::thread> workers;
    for (int w = 0; w < kWorkers; ++w) {
      workers.emplace_back([&, w] {
        const Headers who = as("worker" + std::to_string(w), "screener");
        try {
          while (!stop) {
            const auto next = httpRequest(port, "POST", "/api/v1/bags/next", {}, "application/json", who);
            if (next.status != 200) continue;
            const json body = json::parse(next.body);
            if (body["bag"].is_null()) return;
            const std::int64_t id = body["bag"]["id"];
            const json look{{"volume", body["volume"]}, {"width", 16}, {"height", 16},
                            {"camera", {{"eye", {2, -30, 2}}, {"center", {2, 2, 2}}}}};
            if (httpRequest(port, "POST", "/api/v1/render", look.dump(), "application/json", who).status != 200) continue;
            const json decision{{"leaseToken", body["lease"]["token"]},
                                {"verdict", w % 2 == 0 ? "clear" : "suspect"},
                                {"marks", w % 2 == 0 ? json::array() : json::array({{{"pointMm", {1, 2, 3}}}})}};
            const auto decided = httpRequest(port, "POST", "/api/v1/bags/" + std::to_string(id) + "/decision",
                                             decision.dump(), "application/json", who);
            if (decided.status != 200) continue;
            std::lock_guard lock(mutex);
            reported.push_back({id, json::parse(decided.body)["decision"]["id"]});
          }
        } catch (const std::exception&) {
          // The server is gone: what it answered before is what the test checks.
        }
      });
    }
    testing::waitUntil([&] {
      std::lock_guard lock(mutex);
      return reported.size() >= static_cast<std::size_t>(kDecisionsBeforeKill);
    }, 120s);
    // One screener takes a bag and vanishes with it, as the server dies.
    const auto held = httpRequest(port, "POST", "/api/v1/bags/next", {}, "application/json", as("vanishing", "screener"));
    ASSERT_EQ(held.status, 200u) << held.body;
    heldBag = json::parse(held.body)["bag"]["id"];
    server.signal(SIGKILL);
    EXPECT_EQ(server.wait(), 128 + SIGKILL);
    stop = true;
    for (auto& t : workers) t.join();
  }
  ASSERT_GE(reported.size(), static_cast<std::size_t>(kDecisionsBeforeKill));

  Child server(serveArgs(state, inbox));
  const std::uint16_t port = servingPort(server);
  const Headers sue = as("sue", "supervisor");
  // Every decision the server answered is there, with its bag.decided record.
  for (const Reported& r : reported) {
    const json history = getJson(port, "/api/v1/bags/" + std::to_string(r.bag), sue);
    bool found = false;
    for (const auto& d : history["decisions"]) found = found || d["id"] == r.decision;
    EXPECT_TRUE(found) << "decision " << r.decision << " of bag " << r.bag << " lost";
    bool recorded = false;
    for (const auto& a : history["audit"]) {
      recorded = recorded || (a["action"] == "bag.decided" && a["payload"]["decisionId"] == r.decision);
    }
    EXPECT_TRUE(recorded) << "the audit record of decision " << r.decision << " lost";
  }
  // The bags held at the kill go back to the queue once their lease (2 s) has passed.
  EXPECT_TRUE(testing::waitUntil(
      [&] {
        const json q = getJson(port, "/api/v1/bags", sue)["queues"];
        return q["level1"]["assigned"] == 0 && q["level2"]["assigned"] == 0;
      },
      30s));
  EXPECT_EQ(getJson(port, "/api/v1/bags/" + std::to_string(heldBag), sue)["bag"]["status"], "queued");
  // No bag lost: queued, decided or at level 2, the inbox files were not taken twice.
  const json q = getJson(port, "/api/v1/bags", sue)["queues"];
  const std::int64_t level2 = q["level2"]["queued"];
  EXPECT_EQ(q["level1"]["queued"].get<std::int64_t>() + level2 + q["decidedClear"].get<std::int64_t>() +
                q["decidedSuspect"].get<std::int64_t>(),
            kBags);
  server.signal(SIGTERM);
  EXPECT_EQ(server.wait(), 0) << server.output();

  Child verify({"audit", "verify", "--state-dir", state.string()});
  EXPECT_EQ(verify.wait(), 0) << verify.output();
}

TEST(ScreeningServeTest, ADamagedStoreIsRefusedAtStartAndLeftAlone) {
  testing::TempDir dir("screening-corrupt");
  const fs::path state = dir.path() / "state";
  const fs::path inbox = dir.path() / "inbox";
  fs::create_directories(inbox);
  const fs::path file = state / "screening.db";
  {
    auto store = screening::openStore("sqlite:" + file.string());
    for (int i = 0; i < 50; ++i) {
      screening::NewBag bag;
      bag.filePath = "/scans/" + std::to_string(i) + ".nrrd";
      bag.format = "nrrd";
      store->addBag(bag, {"loader", screening::Role::kSystem}, 1'765'000'000'000 + i);
    }
  }
  const auto size = fs::file_size(file);
  ASSERT_GT(size, 8192u);
  const auto readAll = [&] { return testing::readFile(file); };
  struct Damage {
    std::string name;
    std::string bytes;
    std::string code;
  };
  const std::string whole = readAll();
  for (const Damage& damage : {Damage{"truncated", whole.substr(0, whole.size() / 2 + 100), "store_corrupt"},
                               Damage{"not a database", "these are not the bytes of a store\n", "not_a_store"}}) {
    testing::writeFile(file, damage.bytes);
    Child server(serveArgs(state, inbox));
    EXPECT_EQ(server.wait(), 1) << damage.name << ": " << server.output();
    EXPECT_NE(server.output().find("cannot open the screening store (" + damage.code + ")"), std::string::npos)
        << damage.name << ": " << server.output();
    EXPECT_EQ(server.output().find("unveil: serving"), std::string::npos);
    EXPECT_EQ(readAll(), damage.bytes) << damage.name << ": the store was changed";
  }
}

// A queued bag whose scan is a 2 GiB NRRD (a header, then a sparse file of zeros): loading it takes the decoder
// half a minute on a small machine, far beyond the shutdown grace the tests give.
void queueLargeScan(const fs::path& state, const fs::path& scan) {
  const std::string header = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 1024 1024 2048\nencoding: raw\n\n";
  testing::writeFile(scan, header);
  fs::resize_file(scan, header.size() + (std::uint64_t{1} << 31));
  fs::create_directories(state);
  auto store = screening::openStore(screening::sqliteSpecForStateDir(state));
  screening::NewBag bag;
  bag.source = screening::BagSource::kUpload;
  bag.filePath = scan.string();
  bag.format = "nrrd";
  store->addBag(bag, {"scanner", screening::Role::kSystem}, 1'765'000'000'000);
}

// The decode child the server started (`unveil decode`), once there is one.
std::optional<pid_t> decodeChildOf(pid_t server) {
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream status(entry.path() / "status");
    pid_t parent = -1;
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("PPid:", 0) == 0) parent = std::stoi(line.substr(5));
    }
    std::ifstream cmdline(entry.path() / "cmdline");
    const std::string args((std::istreambuf_iterator<char>(cmdline)), {});
    if (parent == server && args.find(std::string("decode\0", 7)) != std::string::npos) return std::stoi(name);
  }
  return std::nullopt;
}

// Gone, or a zombie waiting for its new parent.
bool processEnded(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string id, name, state;
  return !(stat >> id >> name >> state) || state == "Z" || state == "X";
}

std::int64_t residentKib(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6));
  }
  return 0;
}

std::vector<std::string> largeScanServeArgs(const fs::path& state, const std::string& graceS) {
  return {"serve", "--port", "0", "--backend", "cpu", "--cpu-threads", "2", "--demo-size", "0", "--state-dir",
          state.string(), "--max-volume-memory", "4G", "--prefetch-bags", "1", "--shutdown-grace-s", graceS};
}

// SIGTERM while the bag's scan is being decoded ahead: the decode child is killed at once, the server exits
// cleanly within --shutdown-grace-s, and the bag is still queued (not rejected for a decode it did not finish).
TEST(ScreeningServeTest, SigtermWhileALargeScanIsPrefetchedExitsWithinTheGrace) {
  testing::TempDir dir("screening-shutdown");
  const fs::path state = dir.path() / "state";
  queueLargeScan(state, dir.path() / "large.nrrd");
  constexpr auto kGrace = 5s;
  Child server(largeScanServeArgs(state, "5"));
  servingPort(server);
  std::optional<pid_t> decoder;
  ASSERT_TRUE(testing::waitUntil([&] { return (decoder = decodeChildOf(server.pid())).has_value(); }, 30s))
      << server.output();
  std::this_thread::sleep_for(500ms);  // well into the decode
  ASSERT_FALSE(processEnded(*decoder)) << "the decode ended before the test stopped the server:\n" << server.output();

  const auto signalled = std::chrono::steady_clock::now();
  server.signal(SIGTERM);
  EXPECT_EQ(server.wait(), 0) << server.output();
  const auto took = std::chrono::steady_clock::now() - signalled;
  // Exit status 0 says the server's own watchdog (which ends it with 1 after the grace) did not fire; the time
  // also holds the process's teardown, slow under the sanitizers.
  EXPECT_LT(took, kGrace + 10s) << std::chrono::duration_cast<std::chrono::milliseconds>(took).count() << " ms\n"
                          << server.output();
  EXPECT_TRUE(testing::waitUntil([&] { return processEnded(*decoder); }, 5s)) << "decode child " << *decoder;

  auto store = screening::openStore(screening::sqliteSpecForStateDir(state));
  const auto bag = store->getBag(1);
  ASSERT_TRUE(bag);
  EXPECT_EQ(bag->status, screening::BagStatus::kQueued);
  EXPECT_FALSE(bag->rejectReason);
}

// A decode that cannot be stopped (in the server itself, --decode-in-process) does not hold the shutdown beyond
// its grace either: the process ends at the grace, with status 1 and the reason in its log.
TEST(ScreeningServeTest, ShutdownThatOutlastsItsGraceEndsTheProcessAtTheGrace) {
  testing::TempDir dir("screening-shutdown-in-process");
  const fs::path state = dir.path() / "state";
  queueLargeScan(state, dir.path() / "large.nrrd");
  std::vector<std::string> args = largeScanServeArgs(state, "2");
  args.push_back("--decode-in-process");
  Child server(args);
  servingPort(server);
  // The voxels being read into the server's memory: the decode is under way.
  ASSERT_TRUE(testing::waitUntil([&] { return residentKib(server.pid()) > 300 * 1024; }, 30s)) << server.output();

  const auto signalled = std::chrono::steady_clock::now();
  server.signal(SIGTERM);
  EXPECT_EQ(server.wait(), 1) << server.output();
  const auto took = std::chrono::steady_clock::now() - signalled;
  EXPECT_LT(took, 5s) << std::chrono::duration_cast<std::chrono::milliseconds>(took).count() << " ms";
  EXPECT_NE(server.output().find("did not finish within --shutdown-grace-s 2 s"), std::string::npos)
      << server.output();
}

// Two servers behind one load balancer: one PostgreSQL, one state folder, one inbox. Each scan becomes one bag;
// screeners on both servers take bags at once; every bag is decided exactly once, each server's answers are the
// other's too, and the shared audit chain verifies.
TEST(ScreeningServeTest, TwoServersOnOnePostgresTakeEachScanOnceAndNeverShareABag) {
  constexpr int kBags = 24;
  constexpr int kScreenersPerServer = 4;
  std::unique_ptr<unveil::testing::TempPostgres> postgres;
  std::string spec;
  try {
    postgres = std::make_unique<unveil::testing::TempPostgres>();
    spec = postgres->createDatabase("two_servers");
  } catch (const std::exception& e) {
    GTEST_FAIL() << "this test needs a PostgreSQL server: " << e.what();
  }
  testing::TempDir dir("screening-two-servers");
  const fs::path state = dir.path() / "state";
  const fs::path inbox = dir.path() / "inbox";
  fs::create_directories(inbox);
  for (int i = 0; i < kBags; ++i) testing::writeFile(inbox / ("bag" + std::to_string(i) + ".nrrd"), testing::makeNrrdBytes(8));
  const auto args = [&] {
    std::vector<std::string> a = serveArgs(state, inbox);
    a.insert(a.end(), {"--store", spec, "--lease-s", "120"});
    return a;
  };
  Child first(args());
  Child second(args());
  const std::array<std::uint16_t, 2> ports{servingPort(first), servingPort(second)};
  const Headers sue = as("sue", "supervisor");
  ASSERT_TRUE(testing::waitUntil(
      [&] { return getJson(ports[1], "/api/v1/bags", sue)["queues"]["level1"]["queued"] == kBags; }, 180s))
      << first.output() << second.output();

  std::mutex mutex;
  std::map<std::int64_t, std::string> decidedBy;  // bag -> "screener@server"
  std::vector<std::string> twice;
  std::vector<std::thread> screeners;
  for (int server = 0; server < 2; ++server) {
    for (int s = 0; s < kScreenersPerServer; ++s) {
      screeners.emplace_back([&, server, s] {
        const std::string name = "screener" + std::to_string(server) + "-" + std::to_string(s);
        const Headers who = as(name, "screener");
        for (int tries = 0; tries < 4 * kBags; ++tries) {
          const auto next = httpRequest(ports[server], "POST", "/api/v1/bags/next", {}, "application/json", who);
          if (next.status != 200) continue;
          const json body = json::parse(next.body);
          if (body["bag"].is_null()) return;
          const std::int64_t id = body["bag"]["id"];
          const std::string bagPath = "/api/v1/bags/" + std::to_string(id);
          // The lease is renewed on the other server: it is the store's, not the server's. The bag is shown and
          // decided where it is resident (a server counts what it showed).
          const auto renewed = httpRequest(ports[1 - server], "POST", bagPath + "/lease",
                                           json{{"leaseToken", body["lease"]["token"]}}.dump(), "application/json", who);
          if (renewed.status != 200) continue;
          const json look{{"volume", body["volume"]}, {"width", 16}, {"height", 16},
                          {"camera", {{"eye", {2, -30, 2}}, {"center", {2, 2, 2}}}}};
          if (httpRequest(ports[server], "POST", "/api/v1/render", look.dump(), "application/json", who).status != 200) {
            continue;
          }
          const auto decided = httpRequest(ports[server], "POST", bagPath + "/decision",
                                           json{{"leaseToken", body["lease"]["token"]}, {"verdict", "clear"}}.dump(),
                                           "application/json", who);
          if (decided.status != 200) continue;
          std::lock_guard lock(mutex);
          if (!decidedBy.emplace(id, name).second) twice.push_back(std::to_string(id));
        }
      });
    }
  }
  for (auto& t : screeners) t.join();
  EXPECT_TRUE(twice.empty()) << "decided twice: " << ::testing::PrintToString(twice);
  EXPECT_EQ(decidedBy.size(), static_cast<std::size_t>(kBags));
  std::set<std::string> servers;
  for (const auto& [bag, who] : decidedBy) servers.insert(who.substr(0, std::string("screener0").size()));
  EXPECT_EQ(servers.size(), 2u) << "the screeners of one server took every bag";
  for (const std::uint16_t port : ports) {
    const json q = getJson(port, "/api/v1/bags", sue)["queues"];
    EXPECT_EQ(q["decidedClear"], kBags);
    EXPECT_EQ(q["level1"]["queued"], 0);
    EXPECT_EQ(q["level1"]["assigned"], 0);
    EXPECT_EQ(q["rejected"], 0) << "an inbox file taken by both servers";
  }
  for (const auto& [bag, who] : decidedBy) {
    const json history = getJson(ports[bag % 2], "/api/v1/bags/" + std::to_string(bag), sue);
    ASSERT_EQ(history["decisions"].size(), 1u) << "bag " << bag;
    EXPECT_EQ(history["decisions"][0]["user"], who);
  }
  first.signal(SIGTERM);
  second.signal(SIGTERM);
  EXPECT_EQ(first.wait(), 0) << first.output();
  EXPECT_EQ(second.wait(), 0) << second.output();
  Child verify({"audit", "verify", "--store", spec});
  EXPECT_EQ(verify.wait(), 0) << verify.output();
}

}  // namespace
}  // namespace unveil::server
