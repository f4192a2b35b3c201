// Screening store benchmark: claim + decide + audit append latency percentiles, and sustained audit appends per
// second with one and several threads, on SQLite and PostgreSQL; or (--verify-bags N) how long verifyAudit takes,
// chain and tables, on a store of N decided bags. A timing program, not a test.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "screening/screening_store.h"
#include "screening/store_factory.h"
#include "tests/screening/temp_postgres.h"

namespace {

using namespace unveil::screening;
using Clock = std::chrono::steady_clock;

constexpr const char* kUsage = R"(usage: unveil_store_bench [--backend sqlite|postgres|both] [--cycles N] [--seconds S]
                          [--threads N] [--dir DIR] [--postgres CONNINFO] [--verify-bags N]

  --backend B     which store (default both)
  --cycles N      claim + decide + audit cycles timed one by one (default 500)
  --seconds S     length of each sustained audit-append run (default 5)
  --threads N     threads of the second sustained run (default 8; the first has one)
  --dir DIR       where the SQLite store's folder is made (default /tmp; the folder is removed at the end)
  --postgres C    a PostgreSQL conninfo with an empty database; default: a throw-away server with fsync on
  --verify-bags N instead: fill a store with N bags, each claimed and decided at level 1 (a quarter suspect with
                  one mark, going on to level 2 and decided there), then time verifyAudit (chain and tables) three
                  times; the throw-away PostgreSQL server runs with fsync off for the fill
)";

struct Options {
  std::string backend = "both";
  int cycles = 500;
  int seconds = 5;
  int threads = 8;
  std::string dir;
  std::string postgres;
  int verifyBags = 0;
};

int toInt(const char* text, const char* name, int lo, int hi) {
  char* end = nullptr;
  const long v = std::strtol(text, &end, 10);
  if (*end != '\0' || v < lo || v > hi) {
    throw std::invalid_argument(std::string(name) + " must be an integer in [" + std::to_string(lo) + ", " +
                                std::to_string(hi) + "]");
  }
  return static_cast<int>(v);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    }
    if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
    const char* v = argv[++i];
    if (a == "--backend") {
      o.backend = v;
    } else if (a == "--cycles") {
      o.cycles = toInt(v, "--cycles", 10, 1'000'000);
    } else if (a == "--seconds") {
      o.seconds = toInt(v, "--seconds", 1, 3600);
    } else if (a == "--threads") {
      o.threads = toInt(v, "--threads", 1, 256);
    } else if (a == "--dir") {
      o.dir = v;
    } else if (a == "--postgres") {
      o.postgres = v;
    } else if (a == "--verify-bags") {
      o.verifyBags = toInt(v, "--verify-bags", 1, 10'000'000);
    } else {
      throw std::invalid_argument("unknown option " + a);
    }
  }
  if (o.backend != "sqlite" && o.backend != "postgres" && o.backend != "both") {
    throw std::invalid_argument("--backend must be sqlite, postgres or both");
  }
  return o;
}

TimeMs wallMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

double percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

void printRow(const char* backend, const char* what, const std::vector<double>& v) {
  std::printf("| %s | %s | %d | %.2f | %.2f | %.2f |\n", backend, what, static_cast<int>(v.size()), percentile(v, 0.5),
              percentile(v, 0.99), *std::max_element(v.begin(), v.end()));
}

double appendsPerSecond(ScreeningStore& store, int threads, int seconds) {
  std::atomic<bool> stop{false};
  std::atomic<long long> count{0};
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t) {
    workers.emplace_back([&, t] {
      const Actor actor{"bench-" + std::to_string(t), Role::kScreener};
      long long n = 0;
      while (!stop.load(std::memory_order_relaxed)) {
        store.appendAudit({actor, std::nullopt, "frame.still", {{"pixelSha256", std::string(64, 'f')}, {"n", n}}},
                          wallMs());
        ++n;
      }
      count += n;
    });
  }
  const auto start = Clock::now();
  std::this_thread::sleep_for(std::chrono::seconds(seconds));
  stop = true;
  for (auto& w : workers) w.join();
  return static_cast<double>(count.load()) / std::chrono::duration<double>(Clock::now() - start).count();
}

void bench(const char* name, const std::string& spec, const Options& o) {
  StoreOptions options;
  options.poolSize = std::max(4, o.threads);
  auto store = openStore(spec, options);
  const Actor loader{"loader", Role::kSystem};
  const Actor screener{"bench-screener", Role::kScreener};
  for (int i = 0; i < o.cycles; ++i) {
    NewBag bag;
    bag.filePath = "/bench/" + std::to_string(wallMs()) + "-" + std::to_string(i) + ".nrrd";
    bag.format = "nrrd";
    bag.metadata.flight = "LH1234";
    store->addBag(bag, loader, wallMs());
  }
  std::vector<double> claim, decide, audit, cycle;
  for (int i = 0; i < o.cycles; ++i) {
    const auto t0 = Clock::now();
    const auto c = store->claimNext(screener, 1, 60'000, wallMs());
    const auto t1 = Clock::now();
    if (!c) throw std::runtime_error("the queue ran dry");
    std::vector<Mark> marks;
    if (i % 4 == 0) marks.push_back(Mark{{120.5, 80.25, 300}, MarkLabel::kKnife, std::string("blade")});
    store->decide(c->bag.id, screener, c->lease.token, marks.empty() ? Verdict::kClear : Verdict::kSuspect, marks,
                  wallMs());
    const auto t2 = Clock::now();
    store->appendAudit({screener, c->bag.id, "frame.still", {{"pixelSha256", std::string(64, 'a')}}}, wallMs());
    const auto t3 = Clock::now();
    claim.push_back(ms(t1 - t0));
    decide.push_back(ms(t2 - t1));
    audit.push_back(ms(t3 - t2));
    cycle.push_back(ms(t3 - t0));
  }
  std::printf("\n%s: %s\n\n| backend | operation | n | p50 ms | p99 ms | max ms |\n|---|---|---|---|---|---|\n", name,
              store->describe().c_str());
  printRow(name, "claimNext", claim);
  printRow(name, "decide", decide);
  printRow(name, "appendAudit", audit);
  printRow(name, "claim + decide + audit", cycle);
  const double one = appendsPerSecond(*store, 1, o.seconds);
  const double many = appendsPerSecond(*store, o.threads, o.seconds);
  std::printf("\n%s: sustained audit appends: %.0f /s with 1 thread, %.0f /s with %d threads (%d s each)\n", name, one,
              many, o.threads, o.seconds);
  const auto v = store->verifyAudit();
  std::printf("%s: chain of %lld records %s\n", name, static_cast<long long>(v.records),
              v.ok ? "verifies" : ("BROKEN: " + v.reason).c_str());
  std::fflush(stdout);
}

// A store of o.verifyBags decided bags, then verifyAudit timed; times on the store's clock are made up (1 s apart).
void benchVerify(const char* name, const std::string& spec, const Options& o) {
  auto store = openStore(spec);
  const Actor loader{"loader", Role::kSystem};
  const Actor screener{"bench-screener", Role::kScreener};
  const Actor supervisor{"bench-supervisor", Role::kSupervisor};
  TimeMs t = 1'765'000'000'000;
  const auto fillStart = Clock::now();
  int suspects = 0;
  for (int i = 0; i < o.verifyBags; ++i) {
    NewBag bag;
    bag.filePath = "/bench/verify-" + std::to_string(i) + ".nrrd";
    bag.format = "nrrd";
    bag.metadata.flight = "LH1234";
    store->addBag(bag, loader, t);
    const auto c = store->claimNext(screener, 1, 60'000, t + 1);
    if (!c) throw std::runtime_error("the queue ran dry");
    const bool suspect = i % 4 == 0;
    std::vector<Mark> marks;
    if (suspect) {
      marks.push_back(Mark{{120.5 + 0.125 * (i % 1000), 80.25, 300}, MarkLabel::kKnife, std::string("blade")});
    }
    store->decide(c->bag.id, screener, c->lease.token, suspect ? Verdict::kSuspect : Verdict::kClear, marks, t + 2);
    if (suspect) {
      const auto s = store->claimNext(supervisor, 2, 60'000, t + 3);
      if (!s) throw std::runtime_error("the level-2 queue ran dry");
      store->decide(s->bag.id, supervisor, s->lease.token, Verdict::kClear, {}, t + 4);
      ++suspects;
    }
    t += 1000;
  }
  const double fillS = std::chrono::duration<double>(Clock::now() - fillStart).count();
  std::printf("\n%s: %s\nfilled %d bags (%d decisions) in %.0f s\n\n| backend | bags | decisions | marks | records | "
              "verifyAudit s |\n|---|---|---|---|---|---|\n",
              name, store->describe().c_str(), o.verifyBags, o.verifyBags + suspects, fillS);
  for (int run = 0; run < 3; ++run) {
    const auto t0 = Clock::now();
    const AuditVerification v = store->verifyAudit();
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    if (!v.ok) throw std::runtime_error("the store does not verify: " + v.reason);
    std::printf("| %s | %lld | %lld | %lld | %lld | %.2f |\n", name, static_cast<long long>(v.bags),
                static_cast<long long>(v.decisions), static_cast<long long>(v.marks),
                static_cast<long long>(v.records), s);
    std::fflush(stdout);
  }
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options o = parse(argc, argv);
    if (o.backend != "postgres") {
      // A fresh folder of its own, removed at the end: the benchmark never touches an existing store.
      const std::filesystem::path base = o.dir.empty() ? std::filesystem::path("/tmp") : std::filesystem::path(o.dir);
      const std::filesystem::path dir = base / ("unveil-store-bench-" + std::to_string(::getpid()));
      if (o.verifyBags > 0) {
        benchVerify("sqlite", sqliteSpecForStateDir(dir), o);
      } else {
        bench("sqlite", sqliteSpecForStateDir(dir), o);
      }
      std::filesystem::remove_all(dir);
    }
    if (o.backend != "sqlite") {
      std::unique_ptr<unveil::testing::TempPostgres> server;
      std::string conninfo = o.postgres;
      if (conninfo.empty()) {
        server = std::make_unique<unveil::testing::TempPostgres>(
            unveil::testing::TempPostgres::Options{o.verifyBags == 0});
        conninfo = server->createDatabase("bench");
      }
      if (o.verifyBags > 0) {
        benchVerify("postgres", conninfo, o);
      } else {
        bench("postgres", conninfo, o);
      }
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_store_bench: %s\n", e.what());
    return 1;
  }
}
