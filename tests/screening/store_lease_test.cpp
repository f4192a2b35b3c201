// Claims and leases on both backends: queue order, idempotent claims, renewal, release, expiry and its sweep.
#include <string>

#include "screening/audit_chain.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using LeaseStoreTest = StoreTest;
UNVEIL_STORE_SUITE(LeaseStoreTest);

TEST_P(LeaseStoreTest, ClaimGivesTheOldestQueuedBagOfTheLevel) {
  // Added in this order but scanned in the other: the queue goes by the time a bag entered it.
  const Bag later = store_->addBag(newBag("later.nrrd"), systemActor(), kT0 + 20);
  const Bag earlier = store_->addBag(newBag("earlier.nrrd"), systemActor(), kT0 + 10);
  const auto first = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 100);
  ASSERT_TRUE(first);
  EXPECT_EQ(first->bag.id, earlier.id);
  EXPECT_FALSE(first->resumed);
  EXPECT_EQ(first->bag.status, BagStatus::kAssigned);
  ASSERT_TRUE(first->bag.holder);
  EXPECT_EQ(first->bag.holder->user, "alice");
  EXPECT_EQ(first->bag.holder->assignedMs, kT0 + 100);
  EXPECT_EQ(first->lease.expiresMs, kT0 + 100 + kLeaseMs);
  EXPECT_EQ(first->lease.token.size(), 2 * kLeaseTokenBytes);
  const auto second = store_->claimNext(screener("bob"), 1, kLeaseMs, kT0 + 101);
  ASSERT_TRUE(second);
  EXPECT_EQ(second->bag.id, later.id);
  EXPECT_NE(second->lease.token, first->lease.token);
  EXPECT_FALSE(store_->claimNext(screener("carol"), 1, kLeaseMs, kT0 + 102));
  EXPECT_FALSE(store_->claimNext(supervisor("sue"), 2, kLeaseMs, kT0 + 102));
  const auto holdings = store_->listHoldings();
  ASSERT_EQ(holdings.size(), 2u);
  EXPECT_EQ(holdings[0].holder.user, "alice");
  EXPECT_EQ(holdings[0].bagId, earlier.id);
  EXPECT_EQ(holdings[0].holder.assignedMs, kT0 + 100);
  EXPECT_EQ(holdings[1].holder.user, "bob");
}

TEST_P(LeaseStoreTest, ClaimingAgainHandsTheHolderTheSameLease) {
  store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  store_->addBag(newBag("b.nrrd"), systemActor(), kT0 + 1);
  const auto first = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10);
  const auto again = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 20);
  ASSERT_TRUE(first && again);
  EXPECT_TRUE(again->resumed);
  EXPECT_EQ(again->bag.id, first->bag.id);
  EXPECT_EQ(again->lease.token, first->lease.token);
  EXPECT_EQ(again->lease.expiresMs, first->lease.expiresMs);
  EXPECT_EQ(auditActions(*store_), (std::vector<std::string>{"bag.added", "bag.added", "bag.assigned"}));
  // Holding a level-1 bag, the user gets no level-2 bag until it is decided or given back.
  expectStoreError(
      StoreErrorCode::kAlreadyHolding,
      [&] {
        store_->claimNext({"alice", Role::kSupervisor}, 2, kLeaseMs, kT0 + 30);
      },
      "level 1");
}

TEST_P(LeaseStoreTest, RefusesRolesLevelsAndLeasesOutOfBounds) {
  store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  expectStoreError(
      StoreErrorCode::kNotPermitted, [&] { store_->claimNext(screener("alice"), 2, kLeaseMs, kT0); }, "level 2");
  expectStoreError(
      StoreErrorCode::kNotPermitted, [&] { store_->claimNext(systemActor(), 1, kLeaseMs, kT0); }, "system");
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->claimNext(screener("alice"), 3, kLeaseMs, kT0); }, "level");
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->claimNext(screener("alice"), 1, 10, kT0); }, "lease");
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->claimNext(screener("alice"), 1, kMaxLeaseMs + 1, kT0); }, "lease");
  expectStoreError(
      StoreErrorCode::kInvalidInput,
      [&] {
        store_->claimNext({"alice", static_cast<Role>(42)}, 1, kLeaseMs, kT0);
      },
      "role");
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->claimNext(screener("alice"), 1, kLeaseMs, kMaxTimeMs + 1); },
      "time");
  EXPECT_EQ(store_->queueCounts().level1.queued, 1);
}

TEST_P(LeaseStoreTest, RenewingMovesTheExpiryOnlyForTheHolder) {
  store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10);
  ASSERT_TRUE(claim);
  const BagId id = claim->bag.id;
  const Lease renewed = store_->renewLease(id, screener("alice"), claim->lease.token, 2 * kLeaseMs, kT0 + 50'000);
  EXPECT_EQ(renewed.expiresMs, kT0 + 50'000 + 2 * kLeaseMs);
  EXPECT_EQ(renewed.token, claim->lease.token);
  EXPECT_EQ(store_->getBag(id)->holder->leaseExpiresMs, renewed.expiresMs);
  EXPECT_EQ(auditActions(*store_).back(), kActionLeaseRenewed);

  expectStoreError(
      StoreErrorCode::kLeaseLost,
      [&] { store_->renewLease(id, screener("alice"), "00112233445566778899aabbccddeeff", kLeaseMs, kT0 + 60'000); },
      "token");
  expectStoreError(
      StoreErrorCode::kLeaseLost,
      [&] { store_->renewLease(id, screener("mallory"), claim->lease.token, kLeaseMs, kT0 + 60'000); },
      "another screener");
  expectStoreError(StoreErrorCode::kLeaseLost, [&] {
    store_->renewLease(id, screener("alice"), std::string(1 << 20, 'f'), kLeaseMs, kT0 + 60'000);
  });
  expectStoreError(StoreErrorCode::kLeaseLost,
                   [&] { store_->renewLease(id, screener("alice"), "", kLeaseMs, kT0 + 60'000); });
  expectStoreError(
      StoreErrorCode::kLeaseExpired,
      [&] { store_->renewLease(id, screener("alice"), claim->lease.token, kLeaseMs, renewed.expiresMs); }, "expired");
  expectStoreError(StoreErrorCode::kUnknownBag,
                   [&] { store_->renewLease(id + 100, screener("alice"), claim->lease.token, kLeaseMs, kT0); });
  EXPECT_EQ(store_->getBag(id)->holder->leaseExpiresMs, renewed.expiresMs);
}

TEST_P(LeaseStoreTest, ReleasingPutsTheBagBackInItsOldPlace) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const Bag b = store_->addBag(newBag("b.nrrd"), systemActor(), kT0 + 1);
  const auto claim = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10);
  ASSERT_EQ(claim->bag.id, a.id);
  expectStoreError(StoreErrorCode::kLeaseLost,
                   [&] { store_->release(a.id, screener("bob"), claim->lease.token, kT0 + 11); });
  store_->release(a.id, screener("alice"), claim->lease.token, kT0 + 12);
  const Bag back = *store_->getBag(a.id);
  EXPECT_EQ(back.status, BagStatus::kQueued);
  EXPECT_EQ(back.queuedMs, kT0);
  EXPECT_FALSE(back.holder);
  expectStoreError(
      StoreErrorCode::kLeaseLost, [&] { store_->release(a.id, screener("alice"), claim->lease.token, kT0 + 13); },
      "queue");
  const auto next = store_->claimNext(screener("bob"), 1, kLeaseMs, kT0 + 20);
  EXPECT_EQ(next->bag.id, a.id);
  EXPECT_NE(next->lease.token, claim->lease.token);
  const auto records = store_->listAudit({});
  ASSERT_EQ(records.size(), 5u);
  EXPECT_EQ(records[3].action, kActionLeaseReleased);
  EXPECT_EQ(records[3].user, "alice");
  EXPECT_EQ(nlohmann::json::parse(records[3].payload).at("heldMs"), 2);
  EXPECT_NE(b.id, a.id);
}

TEST_P(LeaseStoreTest, AnExpiredLeaseReturnsTheBagToTheNextClaim) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto alice = store_->claimNext(screener("alice"), 1, 5'000, kT0 + 10);
  ASSERT_TRUE(alice);
  EXPECT_FALSE(store_->claimNext(screener("bob"), 1, kLeaseMs, kT0 + 5'009));
  const auto bob = store_->claimNext(screener("bob"), 1, kLeaseMs, kT0 + 5'010);
  ASSERT_TRUE(bob);
  EXPECT_EQ(bob->bag.id, a.id);
  expectStoreError(
      StoreErrorCode::kLeaseLost,
      [&] { store_->decide(a.id, screener("alice"), alice->lease.token, Verdict::kClear, {}, kT0 + 5'011); },
      "another screener");
  const auto records = store_->listAudit({});
  ASSERT_EQ(records.size(), 4u);
  EXPECT_EQ(records[2].action, kActionLeaseExpired);
  EXPECT_EQ(records[2].user, "alice");
  EXPECT_EQ(records[2].bagId, a.id);
  EXPECT_EQ(records[3].action, kActionBagAssigned);
  EXPECT_EQ(records[3].user, "bob");
}

TEST_P(LeaseStoreTest, TheSweepReturnsEveryExpiredLease) {
  store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  store_->addBag(newBag("b.nrrd"), systemActor(), kT0 + 1);
  store_->addBag(newBag("c.nrrd"), systemActor(), kT0 + 2);
  store_->claimNext(screener("alice"), 1, 5'000, kT0 + 10);
  store_->claimNext(screener("bob"), 1, 8'000, kT0 + 10);
  const auto carol = store_->claimNext(screener("carol"), 1, kLeaseMs, kT0 + 10);
  EXPECT_EQ(store_->sweepExpiredLeases(kT0 + 5'009), 0);
  EXPECT_EQ(store_->sweepExpiredLeases(kT0 + 5'010), 1);
  EXPECT_EQ(store_->sweepExpiredLeases(kT0 + 9'000), 1);
  EXPECT_EQ(store_->sweepExpiredLeases(kT0 + 9'000), 0);
  const auto counts = store_->queueCounts();
  EXPECT_EQ(counts.level1.queued, 2);
  EXPECT_EQ(counts.level1.assigned, 1);
  EXPECT_EQ(counts.level1.oldestQueuedMs, kT0);
  const auto holdings = store_->listHoldings();
  ASSERT_EQ(holdings.size(), 1u);
  EXPECT_EQ(holdings[0].holder.user, "carol");
  EXPECT_EQ(holdings[0].bagId, carol->bag.id);
  EXPECT_TRUE(store_->verifyAudit().ok);
}

TEST_P(LeaseStoreTest, AScreenerWhoseLeaseRanOutGetsAFreshLease) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto first = store_->claimNext(screener("alice"), 1, 5'000, kT0);
  const auto second = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 6'000);
  ASSERT_TRUE(first && second);
  EXPECT_EQ(second->bag.id, a.id);
  EXPECT_FALSE(second->resumed);
  EXPECT_NE(second->lease.token, first->lease.token);
  expectStoreError(
      StoreErrorCode::kLeaseLost,
      [&] { store_->renewLease(a.id, screener("alice"), first->lease.token, kLeaseMs, kT0 + 6'001); }, "token");
  EXPECT_EQ(auditActions(*store_),
            (std::vector<std::string>{"bag.added", "bag.assigned", "lease.expired", "bag.assigned"}));
}

}  // namespace
}  // namespace unveil::screening::testing
