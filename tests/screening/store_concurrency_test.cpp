// Many screeners at once: 32 threads on one store (both backends), and two store instances ("two servers") on one
// PostgreSQL database. Every bag is decided exactly once per level, none is lost, the chain verifies. And a
// PostgreSQL server that drops the store's sessions.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "screening/audit_chain.h"
#include "screening/postgres_store.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using ConcurrentStoreTest = StoreTest;
UNVEIL_STORE_SUITE(ConcurrentStoreTest);

constexpr int kBags = 160;

TimeMs wallMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Which bags a screener decided, and how many claims and releases it made.
struct Tally {
  std::vector<std::pair<BagId, int>> decided;  // bag, level
  std::int64_t claims = 0;
  std::int64_t releases = 0;
  std::vector<std::string> errors;
};

// Level-1 screeners decide every third bag suspect and give every fifth claim back; level-2 screeners work the
// second queue until the first is done and theirs is empty.
void screen(ScreeningStore& store, const Actor& actor, int level, std::atomic<int>& level1Active, Tally& tally) {
  int claimCount = 0;
  for (;;) {
    std::optional<Claim> claim;
    try {
      claim = store.claimNext(actor, level, kLeaseMs, wallMs());
    } catch (const std::exception& e) {
      tally.errors.push_back(std::string("claim: ") + e.what());
      return;
    }
    if (!claim) {
      if (level == 1) return;
      if (level1Active.load() == 0) {
        // One last look: the last level-1 suspect may have been committed after the previous claim.
        claim = store.claimNext(actor, level, kLeaseMs, wallMs());
        if (!claim) return;
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
        continue;
      }
    }
    ++tally.claims;
    try {
      if (++claimCount % 5 == 0) {
        store.release(claim->bag.id, actor, claim->lease.token, wallMs());
        ++tally.releases;
        continue;
      }
      const bool suspect = level == 1 ? claim->bag.id % 3 == 0 : claim->bag.id % 2 == 0;
      std::vector<Mark> marks;
      if (suspect) marks.push_back(mark(100.0 + static_cast<double>(claim->bag.id), 50, 25, MarkLabel::kKnife));
      store.decide(claim->bag.id, actor, claim->lease.token, suspect ? Verdict::kSuspect : Verdict::kClear, marks,
                   wallMs());
      tally.decided.emplace_back(claim->bag.id, level);
    } catch (const std::exception& e) {
      tally.errors.push_back(std::string("decide: ") + e.what());
    }
  }
}

struct Crew {
  ScreeningStore* store;
  int level1;
  int level2;
  std::string prefix;
};

// Runs the crews together and checks the outcome on `check`.
void runScreeners(const std::vector<Crew>& crews, ScreeningStore& check, const std::set<BagId>& bags) {
  std::atomic<int> level1Active{0};
  for (const Crew& c : crews) level1Active += c.level1;
  std::vector<Tally> tallies;
  std::vector<std::thread> threads;
  std::size_t total = 0;
  for (const Crew& c : crews) total += static_cast<std::size_t>(c.level1 + c.level2);
  tallies.resize(total);
  std::size_t k = 0;
  for (const Crew& c : crews) {
    for (int i = 0; i < c.level1 + c.level2; ++i, ++k) {
      const bool first = i < c.level1;
      const Actor actor{c.prefix + (first ? "screener-" : "level2-") + std::to_string(i),
                        first ? Role::kScreener : Role::kLevel2};
      threads.emplace_back([&, actor, first, k, store = c.store] {
        screen(*store, actor, first ? 1 : 2, level1Active, tallies[k]);
        if (first) --level1Active;
      });
    }
  }
  for (auto& t : threads) t.join();

  std::map<BagId, int> level1Decisions;
  std::map<BagId, int> level2Decisions;
  std::int64_t claims = 0;
  std::int64_t releases = 0;
  for (const Tally& t : tallies) {
    for (const auto& e : t.errors) ADD_FAILURE() << e;
    for (const auto& [bag, level] : t.decided) ++(level == 1 ? level1Decisions : level2Decisions)[bag];
    claims += t.claims;
    releases += t.releases;
  }
  std::set<BagId> suspects;
  for (const BagId id : bags) {
    EXPECT_EQ(level1Decisions[id], 1) << "bag " << id << " at level 1";
    if (id % 3 == 0) suspects.insert(id);
    EXPECT_EQ(level2Decisions[id], id % 3 == 0 ? 1 : 0) << "bag " << id << " at level 2";
  }
  EXPECT_EQ(level1Decisions.size(), bags.size());

  // What the store says agrees with what the screeners did.
  std::map<BagId, std::vector<Decision>> byBag;
  DecisionFilter all;
  all.limit = kMaxPageLimit;
  for (;;) {
    const auto page = check.listDecisions(all);
    for (const Decision& d : page.decisions) byBag[d.bagId].push_back(d);
    if (!page.nextAfterId) break;
    all.afterId = page.nextAfterId;
  }
  EXPECT_EQ(byBag.size(), bags.size());
  for (const BagId id : bags) {
    const auto& ds = byBag[id];
    ASSERT_EQ(ds.size(), suspects.count(id) ? 2u : 1u) << "bag " << id;
    if (ds.size() == 2) {
      EXPECT_NE(ds[0].user, ds[1].user) << "four eyes on bag " << id;
    }
    const auto bag = check.getBag(id);
    EXPECT_EQ(bag->status, BagStatus::kDecided) << "bag " << id;
  }
  const QueueCounts counts = check.queueCounts();
  EXPECT_EQ(counts.level1.queued + counts.level1.assigned + counts.level2.queued + counts.level2.assigned, 0);
  EXPECT_EQ(counts.decidedClear + counts.decidedSuspect, static_cast<std::int64_t>(bags.size()));

  const AuditVerification v = check.verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  const auto decisions = static_cast<std::int64_t>(bags.size() + suspects.size());
  EXPECT_EQ(v.records, static_cast<std::int64_t>(bags.size()) + claims + releases + decisions);
}

std::set<BagId> addBags(ScreeningStore& store) {
  std::set<BagId> ids;
  for (int i = 0; i < kBags; ++i) ids.insert(store.addBag(newBag("c" + std::to_string(i)), systemActor(), kT0 + i).id);
  return ids;
}

TEST_P(ConcurrentStoreTest, ThirtyTwoScreenersDecideEveryBagExactlyOnce) {
  StoreOptions options;
  options.poolSize = 8;
  reopen(options);
  const auto bags = addBags(*store_);
  runScreeners({{store_.get(), 24, 8, ""}}, *store_, bags);
}

// Appends from many threads share commits; each caller still gets its own record, or its own error.
TEST_P(ConcurrentStoreTest, ConcurrentAppendsEachGetTheirOwnRecord) {
  StoreOptions options;
  options.poolSize = 8;
  reopen(options);
  const Bag bag = store_->addBag(newBag("frames.nrrd"), systemActor(), kT0);
  constexpr int kThreads = 16;
  constexpr int kAppendsEach = 40;
  std::vector<std::vector<AuditRecord>> written(kThreads);
  std::atomic<int> unknownRefused{0};
  std::atomic<int> otherErrors{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      const Actor actor{"viewer-" + std::to_string(t), Role::kScreener};
      for (int i = 0; i < kAppendsEach; ++i) {
        // Every tenth names a bag that does not exist: it fails alone, whatever it shares a commit with.
        const std::optional<BagId> target = i % 10 == 9 ? std::optional<BagId>(bag.id + 1000) : bag.id;
        try {
          written[t].push_back(store_->appendAudit({actor, target, "frame.still", {{"thread", t}, {"i", i}}}, kT0 + i));
        } catch (const StoreError& e) {
          (e.code() == StoreErrorCode::kUnknownBag ? unknownRefused : otherErrors)++;
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(otherErrors.load(), 0);
  EXPECT_EQ(unknownRefused.load(), kThreads * kAppendsEach / 10);
  std::set<std::int64_t> seqs;
  for (int t = 0; t < kThreads; ++t) {
    ASSERT_EQ(written[t].size(), static_cast<std::size_t>(kAppendsEach - kAppendsEach / 10));
    for (std::size_t k = 0; k < written[t].size(); ++k) {
      const auto payload = nlohmann::json::parse(written[t][k].payload);
      EXPECT_EQ(payload.at("thread"), t);
      EXPECT_EQ(written[t][k].user, "viewer-" + std::to_string(t));
      EXPECT_TRUE(seqs.insert(written[t][k].seq).second) << "seq " << written[t][k].seq << " handed out twice";
      if (k > 0) {
        EXPECT_GT(written[t][k].seq, written[t][k - 1].seq) << "one thread's records stay in its order";
      }
    }
  }
  const AuditVerification v = store_->verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(v.records, 1 + static_cast<std::int64_t>(seqs.size()));
  EXPECT_EQ(*seqs.begin(), 2);
  EXPECT_EQ(*seqs.rbegin(), v.headSeq);
}

TEST(TwoServersTest, TwoStoresOnOnePostgresNeverShareABag) {
  std::string conninfo;
  try {
    conninfo = sharedPostgres().createDatabase("two_servers_" + std::to_string(::getpid()));
  } catch (const std::exception& e) {
    GTEST_FAIL() << "the PostgreSQL tests need a PostgreSQL server: " << e.what();
  }
  StoreOptions options;
  options.poolSize = 6;
  PostgresStore serverA(conninfo, options);
  PostgresStore serverB(conninfo, options);
  const auto bags = addBags(serverA);
  runScreeners({{&serverA, 12, 4, "a-"}, {&serverB, 12, 4, "b-"}}, serverB, bags);
}

// The database server ends every session of the store (a restart, a failover, an administrator): the next
// operations reconnect and go on, and nothing is written twice.
TEST(PostgresConnectionTest, TheStoreReconnectsAfterTheServerDropsItsSessions) {
  const std::string database = "dropped_" + std::to_string(::getpid());
  std::string conninfo;
  try {
    conninfo = sharedPostgres().createDatabase(database);
  } catch (const std::exception& e) {
    GTEST_FAIL() << "the PostgreSQL tests need a PostgreSQL server: " << e.what();
  }
  StoreOptions options;
  options.poolSize = 3;
  PostgresStore store(conninfo, options);
  store.addBag(newBag("before.nrrd"), systemActor(), kT0);
  EXPECT_TRUE(store.getBag(1));
  const std::string dropAll = "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '" + database +
                              "' AND pid <> pg_backend_pid()";
  sharedPostgres().exec("postgres", dropAll);
  const Bag after = store.addBag(newBag("after.nrrd"), systemActor(), kT0 + 1);
  EXPECT_EQ(store.getBag(after.id)->filePath, after.filePath);
  sharedPostgres().exec("postgres", dropAll);
  const auto claim = store.claimNext(screener("alice"), 1, kLeaseMs, kT0 + 2);
  ASSERT_TRUE(claim);
  sharedPostgres().exec("postgres", dropAll);
  store.decide(claim->bag.id, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 3);
  const auto v = store.verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(v.records, 4);
  EXPECT_EQ(store.listBags({}).bags.size(), 2u);
}

TEST(TempPostgresTest, MissingServerBinariesAreNamed) {
  const char* saved = std::getenv("UNVEIL_PG_BIN");
  const std::string keep = saved ? saved : "";
  setenv("UNVEIL_PG_BIN", "/nonexistent/postgresql/bin", 1);
  try {
    unveil::testing::TempPostgres server;
    ADD_FAILURE() << "a server started without binaries";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("install Debian's postgresql package"), std::string::npos) << e.what();
  }
  if (saved) {
    setenv("UNVEIL_PG_BIN", keep.c_str(), 1);
  } else {
    unsetenv("UNVEIL_PG_BIN");
  }
}

}  // namespace
}  // namespace unveil::screening::testing
