// The audit trail on both backends: one record per action in order, appends, filters, export, tampering, observers.
#include <sstream>
#include <string>

#include "screening/audit_chain.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using AuditStoreTest = StoreTest;
UNVEIL_STORE_SUITE(AuditStoreTest);

// A small day at the belt: every kind of state change once.
void screenSomeBags(ScreeningStore& store) {
  const Bag a = store.addBag(newBag("a.nrrd"), systemActor(), kT0);
  store.addBag(newBag("b.nrrd"), systemActor(), kT0 + 1);
  store.addRejectedBag(newBag("c.nrrd"), "truncated file", systemActor(), kT0 + 2);
  const auto first = store.claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10);
  store.renewLease(first->bag.id, screener("alice"), first->lease.token, kLeaseMs, kT0 + 20);
  store.release(first->bag.id, screener("alice"), first->lease.token, kT0 + 30);
  const auto second = store.claimNext(screener("bob"), 1, 1'000, kT0 + 40);
  store.claimNext(screener("carol"), 1, kLeaseMs, kT0 + 2'000);  // bob's lease expired: carol gets a
  const auto third = store.claimNext(screener("bob"), 1, kLeaseMs, kT0 + 2'001);
  store.decide(third->bag.id, screener("bob"), third->lease.token, Verdict::kSuspect, {mark(1, 2, 3, MarkLabel::kGun)},
               kT0 + 3'000);
  store.appendAudit({screener("bob"), a.id, "frame.still", {{"pixelSha256", std::string(64, 'a')}}}, kT0 + 3'001);
  (void)second;
}

TEST_P(AuditStoreTest, EveryStateChangeLeavesOneRecordInOrder) {
  screenSomeBags(*store_);
  const auto records = store_->listAudit({});
  std::vector<std::string> actions;
  for (const auto& r : records) actions.push_back(r.action + ":" + r.user);
  EXPECT_EQ(actions,
            (std::vector<std::string>{"bag.added:loader", "bag.added:loader", "bag.added:loader", "bag.rejected:loader",
                                      "bag.assigned:alice", "lease.renewed:alice", "lease.released:alice",
                                      "bag.assigned:bob", "lease.expired:bob", "bag.assigned:carol", "bag.assigned:bob",
                                      "bag.decided:bob", "frame.still:bob"}));
  std::string prev(kGenesisHash);
  for (std::size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ(records[i].seq, static_cast<std::int64_t>(i + 1));
    EXPECT_EQ(records[i].prevHash, prev);
    EXPECT_EQ(records[i].hash, auditRecordHash(records[i]));
    prev = records[i].hash;
  }
  const AuditVerification v = store_->verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(v.records, 13);
  EXPECT_EQ(v.headSeq, 13);
  EXPECT_EQ(v.headHash, prev);
  // Lease tokens are secrets of their holders: never in the trail.
  const auto claim = store_->claimNext(screener("dave"), 1, kLeaseMs, kT0 + 4'000);
  ASSERT_FALSE(claim);
  for (const auto& r : records) EXPECT_EQ(r.payload.find("token"), std::string::npos) << r.payload;
}

// The server's counters follow the records through the observer: each record once, after its commit, as stored.
TEST_P(AuditStoreTest, TheObserverIsToldOfEachRecordOnceItsTransactionCommitted) {
  std::vector<AuditRecord> told;
  store_->setAuditObserver([&](const AuditRecord& r) { told.push_back(r); });
  screenSomeBags(*store_);
  // Transactions that fail tell nothing: a second bag of one path, a record naming no bag.
  expectStoreError(StoreErrorCode::kDuplicateBag, [&] { store_->addBag(newBag("a.nrrd"), systemActor(), kT0 + 5'000); });
  expectStoreError(StoreErrorCode::kUnknownBag,
                   [&] { store_->appendAudit({screener("bob"), 999, "frame.still", {}}, kT0 + 5'001); });
  const auto records = store_->listAudit({});
  ASSERT_EQ(told.size(), records.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ(told[i].seq, records[i].seq);
    EXPECT_EQ(told[i].action, records[i].action);
    EXPECT_EQ(told[i].payload, records[i].payload);
    EXPECT_EQ(told[i].hash, records[i].hash);
  }
  // What another store object writes (another server on the same database) is that object's to tell.
  const auto other = openStore();
  other->addBag(newBag("z.nrrd"), systemActor(), kT0 + 6'000);
  EXPECT_EQ(told.size(), records.size());
  store_->setAuditObserver(nullptr);
  store_->addBag(newBag("y.nrrd"), systemActor(), kT0 + 7'000);
  EXPECT_EQ(told.size(), records.size());
}

// The example of docs/screening-store.md, whose hash was computed outside unveil from the documented form.
TEST_P(AuditStoreTest, TheFirstRecordIsTheDocumentedExample) {
  store_->addBag(newBag("a.nrrd"), systemActor(), 1'765'000'000'000);
  const auto record = store_->listAudit({}).at(0);
  EXPECT_EQ(record.payload,
            R"({"filePath":"/var/lib/unveil/bags/a.nrrd","format":"nrrd","metadata":{},"source":"inbox"})");
  EXPECT_EQ(record.hash, "7bf8df3be134e9232cdfce6237af4c25ff200c4df9a9e9a105d51e943b52ddc8");
}

TEST_P(AuditStoreTest, OtherActionsAreAppendedWithinTheirLimits) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const AuditRecord r =
      store_->appendAudit({supervisor("sue"), std::nullopt, "session.opened", {{"client", "10.0.0.7"}}}, kT0 + 5);
  EXPECT_EQ(r.seq, 2);
  EXPECT_EQ(r.timeMs, kT0 + 5);
  EXPECT_FALSE(r.bagId);
  EXPECT_EQ(r.role, "supervisor");
  EXPECT_EQ(r.payload, R"({"client":"10.0.0.7"})");
  EXPECT_EQ(store_->appendAudit({screener("alice"), a.id, "frame.still", nullptr}, kT0 + 6).payload, "{}");

  for (const std::string reserved : {"bag.decided", "bag.assigned", "lease.expired", "bag.added"}) {
    expectStoreError(
        StoreErrorCode::kNotPermitted,
        [&] {
          store_->appendAudit({screener("alice"), a.id, reserved, {}}, kT0 + 7);
        },
        "store itself");
  }
  for (const std::string& bad :
       std::vector<std::string>{"", "Frame", "frame.", ".frame", "frame..still", "frame still", "9lives", "frame-still",
                                std::string(kMaxAuditActionBytes + 1, 'a')}) {
    SCOPED_TRACE(bad);
    expectStoreError(
        StoreErrorCode::kInvalidInput,
        [&] {
          store_->appendAudit({screener("alice"), std::nullopt, bad, {}}, kT0 + 7);
        },
        "action");
  }
  expectStoreError(StoreErrorCode::kUnknownBag, [&] {
    store_->appendAudit({screener("alice"), a.id + 1, "frame.still", {}}, kT0 + 7);
  });
  expectStoreError(
      StoreErrorCode::kInvalidInput,
      [&] {
        store_->appendAudit(
            {screener("alice"), std::nullopt, "frame.still", {{"blob", std::string(kMaxAuditPayloadBytes, 'x')}}},
            kT0 + 7);
      },
      "payload");
  expectStoreError(
      StoreErrorCode::kInvalidInput,
      [&] {
        store_->appendAudit({screener("alice"), std::nullopt, "frame.still", nlohmann::json::array({1})}, kT0 + 7);
      },
      "object");
  nlohmann::json deep = 0;
  for (int i = 0; i < 100; ++i) deep = {{"d", deep}};
  expectStoreError(
      StoreErrorCode::kInvalidInput,
      [&] {
        store_->appendAudit({screener("alice"), std::nullopt, "frame.still", deep}, kT0 + 7);
      },
      "deeper");
  EXPECT_EQ(auditCount(*store_), 3);
  EXPECT_TRUE(store_->verifyAudit().ok);
}

TEST_P(AuditStoreTest, ListingFiltersByBagUserTimeAndSequence) {
  screenSomeBags(*store_);
  AuditFilter byBob;
  byBob.user = "bob";
  const auto bob = store_->listAudit(byBob);
  ASSERT_EQ(bob.size(), 5u);
  for (const auto& r : bob) EXPECT_EQ(r.user, "bob");
  AuditFilter byBag;
  byBag.bagId = 1;
  for (const auto& r : store_->listAudit(byBag)) EXPECT_EQ(r.bagId, 1);
  AuditFilter window;
  window.fromMs = kT0 + 10;
  window.toMs = kT0 + 40;
  const auto inWindow = store_->listAudit(window);
  ASSERT_EQ(inWindow.size(), 3u);
  EXPECT_EQ(inWindow[0].action, kActionBagAssigned);
  EXPECT_EQ(inWindow[2].action, kActionLeaseReleased);
  AuditFilter paged;
  paged.afterSeq = 10;
  paged.limit = 2;
  const auto page = store_->listAudit(paged);
  ASSERT_EQ(page.size(), 2u);
  EXPECT_EQ(page[0].seq, 11);
  EXPECT_EQ(page[1].seq, 12);
  AuditFilter badUser;
  badUser.user = std::string(1000, 'u');
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->listAudit(badUser); }, "user");
}

// The export carries, per line, everything the documented canonical form needs; rebuilding it by hand from the
// parsed line gives the stored hash.
TEST_P(AuditStoreTest, ExportedLinesRecomputeToTheirHashes) {
  screenSomeBags(*store_);
  std::stringstream out;
  EXPECT_EQ(exportAuditJsonLines(*store_, {}, out), 13);
  std::string line;
  std::string prev(kGenesisHash);
  int n = 0;
  while (std::getline(out, line)) {
    const auto j = nlohmann::json::parse(line);
    auto field = [](const std::string& name, const std::string& value) {
      return name + " " + std::to_string(value.size()) + "\n" + value + "\n";
    };
    const std::string canonical =
        "unveil-audit-v1\n" + field("seq", std::to_string(j.at("seq").get<std::int64_t>())) +
        field("time_ms", std::to_string(j.at("timeMs").get<std::int64_t>())) + field("user", j.at("user")) +
        field("role", j.at("role")) +
        field("bag", j.at("bag").is_null() ? "" : std::to_string(j.at("bag").get<std::int64_t>())) +
        field("action", j.at("action")) + field("payload", j.at("payload").dump()) + field("prev", j.at("prevHash"));
    EXPECT_EQ(sha256Hex(canonical), j.at("hash")) << line;
    EXPECT_EQ(j.at("prevHash"), prev);
    EXPECT_EQ(j.at("time"), formatUtcMs(j.at("timeMs").get<std::int64_t>()));
    prev = j.at("hash");
    ++n;
  }
  EXPECT_EQ(n, 13);
  AuditFilter byCarol;
  byCarol.user = "carol";
  std::stringstream carol;
  EXPECT_EQ(exportAuditJsonLines(*store_, byCarol, carol), 1);
}

TEST_P(AuditStoreTest, TheDatabaseRefusesToChangeRecords) {
  screenSomeBags(*store_);
  EXPECT_THROW(rawSql("UPDATE audit SET user_name = 'mallory' WHERE seq = 5"), std::runtime_error);
  EXPECT_THROW(rawSql("DELETE FROM audit WHERE seq = 13"), std::runtime_error);
  EXPECT_THROW(rawSql("DELETE FROM audit_head"), std::runtime_error);
  EXPECT_THROW(rawSql("UPDATE decisions SET verdict = 'clear'"), std::runtime_error);
  EXPECT_THROW(rawSql("DELETE FROM marks"), std::runtime_error);
  if (postgres()) {
    EXPECT_THROW(rawSql("TRUNCATE audit"), std::runtime_error);
  }
  EXPECT_EQ(auditCount(*store_), 13);
  EXPECT_TRUE(store_->verifyAudit().ok);
}

TEST_P(AuditStoreTest, AChangedRecordIsNamed) {
  screenSomeBags(*store_);
  removeAppendOnlyGuards();
  rawSql("UPDATE audit SET payload = '{\"verdict\":\"clear\"}' WHERE seq = 12");
  const AuditVerification v = store_->verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_EQ(v.badSeq, 12);
  EXPECT_NE(v.reason.find("changed"), std::string::npos) << v.reason;
}

TEST_P(AuditStoreTest, ARecordRehashedAfterAChangeBreaksTheNextLink) {
  screenSomeBags(*store_);
  auto r = store_->listAudit({}).at(4);
  r.user = "mallory";
  const std::string forged = auditRecordHash(r);
  removeAppendOnlyGuards();
  rawSql("UPDATE audit SET user_name = 'mallory', hash = '" + forged + "' WHERE seq = 5");
  const AuditVerification v = store_->verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_EQ(v.badSeq, 6);
  EXPECT_NE(v.reason.find("does not chain"), std::string::npos) << v.reason;
}

TEST_P(AuditStoreTest, ADeletedRecordIsNamed) {
  screenSomeBags(*store_);
  removeAppendOnlyGuards();
  rawSql("DELETE FROM audit WHERE seq = 7");
  const AuditVerification v = store_->verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_EQ(v.badSeq, 7);
  EXPECT_NE(v.reason.find("missing"), std::string::npos) << v.reason;
}

TEST_P(AuditStoreTest, DeletedLastRecordsAreFoundThroughTheHead) {
  screenSomeBags(*store_);
  removeAppendOnlyGuards();
  rawSql("DELETE FROM audit WHERE seq >= 12");
  const AuditVerification v = store_->verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_EQ(v.badSeq, 12);
  EXPECT_NE(v.reason.find("deleted"), std::string::npos) << v.reason;
  EXPECT_EQ(v.records, 11);
}

TEST_P(AuditStoreTest, TheChainGoesOnAcrossReopening) {
  screenSomeBags(*store_);
  reopen();
  store_->appendAudit({supervisor("sue"), std::nullopt, "session.closed", {}}, kT0 + 10'000);
  const auto v = store_->verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(v.records, 14);
}

}  // namespace
}  // namespace unveil::screening::testing
