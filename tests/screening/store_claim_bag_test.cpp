// Claims of a named level-2 bag on both backends: that bag or a refusal with its code, atomic between two claimants.
#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using ClaimBagStoreTest = StoreTest;
UNVEIL_STORE_SUITE(ClaimBagStoreTest);

// Adds a bag and sends it to level 2 through a level-1 suspect decision by `screenerName`.
Bag suspectAtLevel2(ScreeningStore& store, const std::string& path, const std::string& screenerName, TimeMs atMs) {
  store.addBag(newBag(path), systemActor(), atMs);
  const auto claim = store.claimNext(screener(screenerName), 1, kLeaseMs, atMs + 1);
  EXPECT_TRUE(claim);
  const auto outcome = store.decide(claim->bag.id, screener(screenerName), claim->lease.token, Verdict::kSuspect,
                                    {mark(1, 2, 3, MarkLabel::kKnife)}, atMs + 2);
  EXPECT_EQ(outcome.bag.level, 2);
  return outcome.bag;
}

TEST_P(ClaimBagStoreTest, GivesTheNamedBagNotTheOldest) {
  const Bag oldest = suspectAtLevel2(*store_, "one.nrrd", "alice", kT0);
  const Bag second = suspectAtLevel2(*store_, "two.nrrd", "bob", kT0 + 100);
  const Claim claim = store_->claimBag(second.id, supervisor("sue"), 2, kLeaseMs, kT0 + 1'000);
  EXPECT_EQ(claim.bag.id, second.id);
  EXPECT_FALSE(claim.resumed);
  EXPECT_EQ(claim.bag.status, BagStatus::kAssigned);
  ASSERT_TRUE(claim.bag.holder);
  EXPECT_EQ(claim.bag.holder->user, "sue");
  EXPECT_EQ(claim.lease.expiresMs, kT0 + 1'000 + kLeaseMs);
  // The oldest still waits for the next claim in queue order.
  const auto next = store_->claimNext(level2("lee"), 2, kLeaseMs, kT0 + 1'001);
  ASSERT_TRUE(next);
  EXPECT_EQ(next->bag.id, oldest.id);
  // The record says that the bag was asked for by its id; a claim in queue order does not.
  AuditFilter filter;
  filter.bagId = second.id;
  const auto records = store_->listAudit(filter);
  ASSERT_FALSE(records.empty());
  EXPECT_EQ(records.back().action, "bag.assigned");
  EXPECT_EQ(records.back().user, "sue");
  const auto payload = nlohmann::json::parse(records.back().payload);
  EXPECT_EQ(payload.value("byId", false), true);
  EXPECT_EQ(payload.at("level"), 2);
  filter.bagId = oldest.id;
  const auto oldestRecords = store_->listAudit(filter);
  EXPECT_FALSE(nlohmann::json::parse(oldestRecords.back().payload).contains("byId"));
}

TEST_P(ClaimBagStoreTest, TheHolderGetsTheSameLeaseBackAndNoOtherBag) {
  const Bag a = suspectAtLevel2(*store_, "one.nrrd", "alice", kT0);
  const Bag b = suspectAtLevel2(*store_, "two.nrrd", "bob", kT0 + 100);
  const Claim first = store_->claimBag(a.id, supervisor("sue"), 2, kLeaseMs, kT0 + 1'000);
  const Claim again = store_->claimBag(a.id, supervisor("sue"), 2, kLeaseMs, kT0 + 2'000);
  EXPECT_TRUE(again.resumed);
  EXPECT_EQ(again.lease.token, first.lease.token);
  EXPECT_EQ(again.lease.expiresMs, first.lease.expiresMs);
  expectStoreError(
      StoreErrorCode::kAlreadyHolding, [&] { store_->claimBag(b.id, supervisor("sue"), 2, kLeaseMs, kT0 + 3'000); },
      "you hold bag " + std::to_string(a.id));
  // A bag that cannot be had says so first, whatever the caller holds.
  const Bag c = suspectAtLevel2(*store_, "three.nrrd", "bob", kT0 + 200);
  const Claim toms = store_->claimBag(c.id, supervisor("tom"), 2, kLeaseMs, kT0 + 300);
  store_->decide(c.id, supervisor("tom"), toms.lease.token, Verdict::kClear, {}, kT0 + 400);
  expectStoreError(
      StoreErrorCode::kAlreadyDecided, [&] { store_->claimBag(c.id, supervisor("sue"), 2, kLeaseMs, kT0 + 3'000); },
      "already decided");
  // A level-1 bag the caller holds is not handed back as a level-2 one.
  store_->addBag(newBag("four.nrrd"), systemActor(), kT0 + 500);
  const auto mine = store_->claimNext(screener("sam"), 1, kLeaseMs, kT0 + 600);
  ASSERT_TRUE(mine);
  expectStoreError(
      StoreErrorCode::kNotPermitted, [&] { store_->claimBag(mine->bag.id, screener("sam"), 2, kLeaseMs, kT0 + 700); },
      "level 2");
  expectStoreError(
      StoreErrorCode::kAlreadyHolding,
      [&] { store_->claimBag(mine->bag.id, supervisor("sam"), 2, kLeaseMs, kT0 + 700); },
      "at level 1");
}

TEST_P(ClaimBagStoreTest, RefusesABagThatDoesNotWaitAtLevel2) {
  const Bag held = suspectAtLevel2(*store_, "held.nrrd", "alice", kT0);
  const Bag cleared = suspectAtLevel2(*store_, "cleared.nrrd", "bob", kT0 + 100);
  const Bag level1 = store_->addBag(newBag("level1.nrrd"), systemActor(), kT0 + 150);
  const Bag rejected = store_->addRejectedBag(newBag("broken.nrrd"), "no header", systemActor(), kT0 + 160);
  const Claim sues = store_->claimBag(cleared.id, supervisor("sue"), 2, kLeaseMs, kT0 + 200);
  store_->decide(cleared.id, supervisor("sue"), sues.lease.token, Verdict::kClear, {}, kT0 + 300);
  const Claim toms = store_->claimBag(held.id, supervisor("tom"), 2, kLeaseMs, kT0 + 400);

  expectStoreError(
      StoreErrorCode::kBagUnavailable, [&] { store_->claimBag(held.id, supervisor("sue"), 2, kLeaseMs, kT0 + 500); },
      "held by tom");
  expectStoreError(
      StoreErrorCode::kBagUnavailable, [&] { store_->claimBag(level1.id, supervisor("sue"), 2, kLeaseMs, kT0 + 500); },
      "waits at level 1");
  expectStoreError(
      StoreErrorCode::kAlreadyDecided,
      [&] { store_->claimBag(cleared.id, supervisor("sue"), 2, kLeaseMs, kT0 + 500); }, "decided (clear)");
  expectStoreError(
      StoreErrorCode::kBagRejected, [&] { store_->claimBag(rejected.id, supervisor("sue"), 2, kLeaseMs, kT0 + 500); },
      "no header");
  expectStoreError(
      StoreErrorCode::kUnknownBag, [&] { store_->claimBag(9'999, supervisor("sue"), 2, kLeaseMs, kT0 + 500); });
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->claimBag(0, supervisor("sue"), 2, kLeaseMs, kT0 + 500); }, "bagId");
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->claimBag(-4, supervisor("sue"), 2, kLeaseMs, kT0 + 500); }, "bagId");
  // Level 1 goes in queue order only, and a screener takes no level-2 bag.
  expectStoreError(
      StoreErrorCode::kNotPermitted, [&] { store_->claimBag(level1.id, supervisor("sue"), 1, kLeaseMs, kT0 + 500); },
      "queue order");
  expectStoreError(
      StoreErrorCode::kNotPermitted, [&] { store_->claimBag(held.id, screener("sam"), 2, kLeaseMs, kT0 + 500); },
      "level 2");
  // None of the refusals changed anything: tom still holds his bag with his lease.
  const auto bag = store_->getBag(held.id);
  ASSERT_TRUE(bag && bag->holder);
  EXPECT_EQ(bag->holder->user, "tom");
  EXPECT_EQ(bag->holder->leaseExpiresMs, toms.lease.expiresMs);
}

TEST_P(ClaimBagStoreTest, TheLevel1ScreenerMayNotTakeTheirOwnSuspectAtLevel2) {
  // A level-2 screener decided the bag at level 1: four eyes, someone else decides it at level 2.
  store_->addBag(newBag("one.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(level2("lee"), 1, kLeaseMs, kT0 + 1);
  ASSERT_TRUE(claim);
  store_->decide(claim->bag.id, level2("lee"), claim->lease.token, Verdict::kSuspect, {mark(1, 2, 3)}, kT0 + 2);
  expectStoreError(
      StoreErrorCode::kNotPermitted, [&] { store_->claimBag(claim->bag.id, level2("lee"), 2, kLeaseMs, kT0 + 3); },
      "at level 1");
  EXPECT_EQ(store_->claimBag(claim->bag.id, supervisor("sue"), 2, kLeaseMs, kT0 + 4).bag.id, claim->bag.id);
}

TEST_P(ClaimBagStoreTest, AnExpiredLeaseOnTheNamedBagGoesBackFirst) {
  const Bag a = suspectAtLevel2(*store_, "one.nrrd", "alice", kT0);
  store_->claimBag(a.id, supervisor("tom"), 2, 1'000, kT0 + 10);
  const Claim sues = store_->claimBag(a.id, supervisor("sue"), 2, kLeaseMs, kT0 + 1'010);
  EXPECT_EQ(sues.bag.holder->user, "sue");
  const auto actions = auditActions(*store_);
  ASSERT_GE(actions.size(), 2u);
  EXPECT_EQ(actions[actions.size() - 2], "lease.expired");
  EXPECT_EQ(actions.back(), "bag.assigned");
}

TEST_P(ClaimBagStoreTest, OfTwoClaimsOfOneBagOneGetsIt) {
  const Bag a = suspectAtLevel2(*store_, "one.nrrd", "alice", kT0);
  // Two servers on one store, each with its supervisor asking for the same bag at the same moment.
  constexpr int kRounds = 8;
  for (int round = 0; round < kRounds; ++round) {
    const auto other = openStore();
    std::atomic<int> won{0};
    std::atomic<int> unavailable{0};
    std::vector<std::thread> threads;
    const TimeMs atMs = kT0 + 10'000 + round * 2'000;
    for (int i = 0; i < 2; ++i) {
      threads.emplace_back([&, i] {
        ScreeningStore& store = i == 0 ? *store_ : *other;
        try {
          store.claimBag(a.id, supervisor(i == 0 ? "sue" : "tom"), 2, kMinLeaseMs, atMs);
          ++won;
        } catch (const StoreError& e) {
          if (e.code() == StoreErrorCode::kBagUnavailable) {
            ++unavailable;
          } else {
            ADD_FAILURE() << toString(e.code()) << ": " << e.what();
          }
        }
      });
    }
    for (auto& t : threads) t.join();
    EXPECT_EQ(won.load(), 1) << "round " << round;
    EXPECT_EQ(unavailable.load(), 1) << "round " << round;
    // The lease lasts a second: the next round's claims find it expired and race again.
  }
  EXPECT_EQ(store_->listHoldings().size(), 1u);
}

}  // namespace
}  // namespace unveil::screening::testing
