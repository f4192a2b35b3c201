// Bags on both backends: adding with metadata, duplicates by path and content, hostile metadata, rejected bags.
#include <string>

#include "screening/audit_chain.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using BagStoreTest = StoreTest;
UNVEIL_STORE_SUITE(BagStoreTest);

TEST_P(BagStoreTest, AddsABagQueuedAtLevelOneWithItsMetadata) {
  NewBag nb = newBag("a.nrrd");
  nb.source = BagSource::kUpload;
  nb.metadata.scanner = "CT-80 lane 3";
  nb.metadata.flight = "LH1234";
  nb.metadata.scanTimeMs = kT0 - 60'000;
  nb.metadata.extra = {{"belt", 3}, {"tags", {"fragile", "priority"}}, {"weightKg", 17.5}};
  const Bag added = store_->addBag(nb, systemActor(), kT0);
  EXPECT_GT(added.id, 0);
  EXPECT_EQ(added.status, BagStatus::kQueued);
  EXPECT_EQ(added.level, 1);
  EXPECT_EQ(added.createdMs, kT0);
  EXPECT_EQ(added.queuedMs, kT0);
  EXPECT_EQ(added.source, BagSource::kUpload);
  EXPECT_FALSE(added.holder);

  for (const auto& found : {store_->getBag(added.id), store_->findBagByPath(nb.filePath)}) {
    ASSERT_TRUE(found);
    EXPECT_EQ(found->id, added.id);
    EXPECT_EQ(found->filePath, nb.filePath);
    EXPECT_EQ(found->format, "nrrd");
    EXPECT_EQ(found->metadata.scanner, nb.metadata.scanner);
    EXPECT_EQ(found->metadata.flight, nb.metadata.flight);
    EXPECT_EQ(found->metadata.scanTimeMs, nb.metadata.scanTimeMs);
    EXPECT_EQ(found->metadata.extra, nb.metadata.extra);
  }
  EXPECT_FALSE(store_->getBag(added.id + 1));
  EXPECT_FALSE(store_->findBagByPath("/nowhere.nrrd"));

  const auto audit = store_->listAudit({});
  ASSERT_EQ(audit.size(), 1u);
  EXPECT_EQ(audit[0].action, kActionBagAdded);
  EXPECT_EQ(audit[0].bagId, added.id);
  EXPECT_EQ(audit[0].user, "loader");
  EXPECT_EQ(audit[0].role, "system");
  const auto payload = nlohmann::json::parse(audit[0].payload);
  EXPECT_EQ(payload.at("filePath"), nb.filePath);
  EXPECT_EQ(payload.at("metadata").at("flight"), "LH1234");
  EXPECT_EQ(payload.at("metadata").at("extra"), nb.metadata.extra);
}

// A byte-identical scan under another name is one scan: one bag that is not rejected per content hash, the earlier
// named in the refusal; a copy may be kept as rejected; a bag rejected later frees its content.
TEST_P(BagStoreTest, AByteIdenticalScanUnderAnotherNameIsRefusedNamingTheEarlierBag) {
  const std::string sha(64, 'a');
  NewBag first = newBag("lane3/bag-0417.nrrd");
  first.contentSha256 = sha;
  const Bag a = store_->addBag(first, systemActor(), kT0);
  EXPECT_EQ(a.contentSha256, sha);
  EXPECT_EQ(store_->getBag(a.id)->contentSha256, sha);
  ASSERT_TRUE(store_->findBagByContent(sha));
  EXPECT_EQ(store_->findBagByContent(sha)->id, a.id);
  EXPECT_FALSE(store_->findBagByContent(std::string(64, 'b')));
  NewBag copy = newBag("lane3/bag-0417-again.nrrd");
  copy.contentSha256 = sha;
  const std::string queued = expectStoreError(
      StoreErrorCode::kDuplicateBag, [&] { store_->addBag(copy, systemActor(), kT0 + 1); },
      "bag " + std::to_string(a.id) + " already");
  EXPECT_NE(queued.find("bag-0417.nrrd, queued at level 1"), std::string::npos) << queued;
  // Kept as a rejected bag that says why: it shares the content and is never screened.
  const Bag kept = store_->addRejectedBag(copy, queued, systemActor(), kT0 + 2);
  EXPECT_EQ(kept.status, BagStatus::kRejected);
  EXPECT_EQ(store_->findBagByContent(sha)->id, a.id);

  // Decided, it is still the scan's bag.
  const auto claim = store_->claimNext(screener("sam"), 1, kLeaseMs, kT0 + 10);
  store_->decide(claim->bag.id, screener("sam"), claim->lease.token, Verdict::kClear, {}, kT0 + 20);
  NewBag third = newBag("upload-1.nrrd");
  third.source = BagSource::kUpload;
  third.contentSha256 = sha;
  expectStoreError(
      StoreErrorCode::kDuplicateBag, [&] { store_->addBag(third, systemActor(), kT0 + 30); }, "decided clear");

  // A bag rejected later (its scan stopped loading) no longer holds its content.
  NewBag other = newBag("b.nrrd");
  other.contentSha256 = std::string(64, 'c');
  const Bag b = store_->addBag(other, systemActor(), kT0 + 40);
  store_->rejectBag(b.id, "the scan no longer loads", systemActor(), kT0 + 41);
  EXPECT_FALSE(store_->findBagByContent(*other.contentSha256));
  other.filePath = "b-again.nrrd";
  EXPECT_EQ(store_->addBag(other, systemActor(), kT0 + 42).status, BagStatus::kQueued);

  // The hash is in the chain's bag.added record, and the verification compares the column with it.
  const auto added = store_->listAudit({});
  EXPECT_EQ(nlohmann::json::parse(added.at(0).payload).at("contentSha256"), sha);
  EXPECT_TRUE(store_->verifyAudit().ok) << store_->verifyAudit().reason;

  NewBag bad = newBag("c.nrrd");
  bad.contentSha256 = "ABC";
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->addBag(bad, systemActor(), kT0 + 50); }, "contentSha256");
  expectStoreError(StoreErrorCode::kInvalidInput, [&] { store_->findBagByContent(std::string(64, 'G')); });
  EXPECT_FALSE(store_->findBagByPath("c.nrrd"));
}

TEST_P(BagStoreTest, AContentHashChangedInTheTableIsFoundByTheVerification) {
  NewBag nb = newBag("a.nrrd");
  nb.contentSha256 = std::string(64, 'a');
  const Bag a = store_->addBag(nb, systemActor(), kT0);
  store_->addBag(newBag("b.nrrd"), systemActor(), kT0 + 1);
  rawSql("UPDATE bags SET content_sha256 = '" + std::string(64, 'd') + "' WHERE id = " + std::to_string(a.id));
  const AuditVerification v = store_->verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_NE(v.reason.find("content_sha256"), std::string::npos) << v.reason;
}

TEST_P(BagStoreTest, RefusesASecondBagWithTheSamePath) {
  store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  expectStoreError(
      StoreErrorCode::kDuplicateBag, [&] { store_->addBag(newBag("a.nrrd"), systemActor(), kT0 + 1); }, "a.nrrd");
  EXPECT_EQ(store_->listBags({}).bags.size(), 1u);
  EXPECT_EQ(auditCount(*store_), 1);
}

TEST_P(BagStoreTest, RefusesHostileBagFieldsAndStoresNothing) {
  struct Case {
    const char* what;
    NewBag bag;
    const char* field;
  };
  std::vector<Case> cases;
  auto add = [&](const char* what, const char* field, auto change) {
    NewBag b = newBag("hostile.nrrd");
    change(b);
    cases.push_back({what, b, field});
  };
  add("huge extra", "metadata.extra", [](NewBag& b) { b.metadata.extra = {{"blob", std::string(9000, 'x')}}; });
  add("many keys", "metadata.extra", [](NewBag& b) {
    for (int i = 0; i < 5000; ++i) b.metadata.extra["k" + std::to_string(i)] = i;
  });
  add("deep extra", "metadata.extra", [](NewBag& b) {
    nlohmann::json deep = 1;
    for (int i = 0; i < 40; ++i) deep = nlohmann::json::array({deep});
    b.metadata.extra = {{"deep", deep}};
  });
  add("extra not an object", "metadata.extra", [](NewBag& b) { b.metadata.extra = nlohmann::json::array({1, 2}); });
  add("extra bad UTF-8", "metadata.extra", [](NewBag& b) { b.metadata.extra = {{"k", std::string("\xff\xfe")}}; });
  add("long scanner", "metadata.scanner",
      [](NewBag& b) { b.metadata.scanner = std::string(kMaxScannerBytes + 1, 's'); });
  add("flight with a line feed", "metadata.flight", [](NewBag& b) { b.metadata.flight = "LH\n1234"; });
  add("negative scan time", "metadata.scanTimeMs", [](NewBag& b) { b.metadata.scanTimeMs = -5; });
  add("empty path", "filePath", [](NewBag& b) { b.filePath.clear(); });
  add("long path", "filePath", [](NewBag& b) { b.filePath = "/" + std::string(kMaxFilePathBytes, 'p'); });
  add("NUL in path", "filePath", [](NewBag& b) { b.filePath = std::string("/a\0b", 4); });
  add("overlong UTF-8 in path", "filePath", [](NewBag& b) { b.filePath = "/a\xc0\xaf"; });
  add("surrogate in path", "filePath", [](NewBag& b) { b.filePath = "/a\xed\xa0\x80"; });
  add("format with capitals", "format", [](NewBag& b) { b.format = "NRRD"; });
  add("empty format", "format", [](NewBag& b) { b.format.clear(); });
  add("unknown source", "source", [](NewBag& b) { b.source = static_cast<BagSource>(9); });
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    expectStoreError(
        StoreErrorCode::kInvalidInput, [&] { store_->addBag(c.bag, systemActor(), kT0); }, c.field);
  }
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->addBag(newBag("t.nrrd"), systemActor(), -1); }, "time");
  expectStoreError(
      StoreErrorCode::kInvalidInput,
      [&] {
        store_->addBag(newBag("t.nrrd"), {std::string(kMaxUserBytes + 1, 'u'), Role::kSystem}, kT0);
      },
      "user");
  expectStoreError(
      StoreErrorCode::kInvalidInput,
      [&] {
        store_->addBag(newBag("t.nrrd"), {"", Role::kSystem}, kT0);
      },
      "user");
  EXPECT_TRUE(store_->listBags({}).bags.empty());
  EXPECT_EQ(auditCount(*store_), 0);
  // The limits themselves are allowed.
  NewBag edge = newBag("edge.nrrd");
  edge.metadata.scanner = std::string(kMaxScannerBytes, 's');
  edge.metadata.extra = {{"blob", std::string(kMaxMetadataExtraBytes - 20, 'x')}};
  EXPECT_NO_THROW(store_->addBag(edge, systemActor(), kT0));
}

TEST_P(BagStoreTest, ARejectedBagKeepsTheLoadersReasonAndIsNeverQueued) {
  const Bag bad =
      store_->addRejectedBag(newBag("broken.nrrd"), "NRRD header: unknown type 'int128'", systemActor(), kT0);
  EXPECT_EQ(bad.status, BagStatus::kRejected);
  EXPECT_EQ(bad.rejectReason, "NRRD header: unknown type 'int128'");
  EXPECT_FALSE(store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 1));
  EXPECT_FALSE(store_->claimNext(supervisor("sue"), 2, kLeaseMs, kT0 + 1));
  EXPECT_EQ(store_->queueCounts().rejected, 1);
  EXPECT_EQ(store_->queueCounts().level1.queued, 0);
  EXPECT_EQ(auditActions(*store_), (std::vector<std::string>{"bag.added", "bag.rejected"}));
  expectStoreError(
      StoreErrorCode::kInvalidInput,
      [&] {
        store_->addRejectedBag(newBag("b2.nrrd"), std::string(kMaxRejectReasonBytes + 1, 'r'), systemActor(), kT0);
      },
      "reason");
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->addRejectedBag(newBag("b2.nrrd"), "", systemActor(), kT0); },
      "reason");
}

TEST_P(BagStoreTest, RejectingTakesAQueuedOrAssignedBagOutForGood) {
  const Bag queued = store_->addBag(newBag("q.nrrd"), systemActor(), kT0);
  const Bag held = store_->addBag(newBag("h.nrrd"), systemActor(), kT0 + 1);
  const Bag done = store_->addBag(newBag("d.nrrd"), systemActor(), kT0 + 2);
  const auto claimQ = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10);
  ASSERT_TRUE(claimQ);
  store_->release(claimQ->bag.id, screener("alice"), claimQ->lease.token, kT0 + 11);

  expectStoreError(
      StoreErrorCode::kNotPermitted, [&] { store_->rejectBag(queued.id, "unreadable", screener("alice"), kT0 + 20); },
      "reject");
  const Bag r1 = store_->rejectBag(queued.id, "unreadable", supervisor("sue"), kT0 + 20);
  EXPECT_EQ(r1.status, BagStatus::kRejected);
  EXPECT_EQ(r1.rejectReason, "unreadable");

  const auto claim = store_->claimNext(screener("bob"), 1, kLeaseMs, kT0 + 30);
  ASSERT_TRUE(claim);
  EXPECT_EQ(claim->bag.id, held.id);
  const Bag r2 = store_->rejectBag(held.id, "volume has zero slices", systemActor(), kT0 + 31);
  EXPECT_EQ(r2.status, BagStatus::kRejected);
  EXPECT_FALSE(r2.holder);
  expectStoreError(
      StoreErrorCode::kBagRejected,
      [&] { store_->decide(held.id, screener("bob"), claim->lease.token, Verdict::kClear, {}, kT0 + 32); },
      "zero slices");

  const auto claimD = store_->claimNext(screener("bob"), 1, kLeaseMs, kT0 + 40);
  ASSERT_TRUE(claimD);
  EXPECT_EQ(claimD->bag.id, done.id);
  store_->decide(done.id, screener("bob"), claimD->lease.token, Verdict::kClear, {}, kT0 + 41);
  expectStoreError(StoreErrorCode::kAlreadyDecided,
                   [&] { store_->rejectBag(done.id, "late", systemActor(), kT0 + 50); });
  expectStoreError(StoreErrorCode::kBagRejected,
                   [&] { store_->rejectBag(queued.id, "again", systemActor(), kT0 + 50); });
  expectStoreError(
      StoreErrorCode::kUnknownBag, [&] { store_->rejectBag(9999, "who", systemActor(), kT0 + 50); }, "9999");
  const auto history = store_->bagHistory(held.id);
  ASSERT_TRUE(history);
  const auto payload = nlohmann::json::parse(history->audit.back().payload);
  EXPECT_EQ(history->audit.back().action, kActionBagRejected);
  EXPECT_EQ(payload.at("previousStatus"), "assigned");
  EXPECT_EQ(payload.at("holder"), "bob");
}

TEST_P(BagStoreTest, ListsBagsByStatusAndLevelInPages) {
  std::vector<BagId> ids;
  for (int i = 0; i < 5; ++i)
    ids.push_back(store_->addBag(newBag(std::to_string(i) + ".nrrd"), systemActor(), kT0 + i).id);
  const auto claim = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10);
  store_->decide(claim->bag.id, screener("alice"), claim->lease.token, Verdict::kSuspect, {mark(1, 2, 3)}, kT0 + 11);

  BagFilter all;
  all.limit = 2;
  std::vector<BagId> seen;
  for (;;) {
    const BagPage page = store_->listBags(all);
    for (const Bag& b : page.bags) seen.push_back(b.id);
    if (!page.nextAfterId) break;
    all.afterId = page.nextAfterId;
  }
  EXPECT_EQ(seen, ids);

  BagFilter level2;
  level2.level = 2;
  const auto l2 = store_->listBags(level2).bags;
  ASSERT_EQ(l2.size(), 1u);
  EXPECT_EQ(l2[0].id, ids[0]);
  BagFilter queued;
  queued.status = BagStatus::kQueued;
  queued.level = 1;
  EXPECT_EQ(store_->listBags(queued).bags.size(), 4u);
  for (const int bad : {0, -1, kMaxPageLimit + 1}) {
    BagFilter f;
    f.limit = bad;
    expectStoreError(
        StoreErrorCode::kInvalidInput, [&] { store_->listBags(f); }, "limit");
  }
  BagFilter badLevel;
  badLevel.level = 3;
  expectStoreError(
      StoreErrorCode::kInvalidInput, [&] { store_->listBags(badLevel); }, "level");
}

}  // namespace
}  // namespace unveil::screening::testing
