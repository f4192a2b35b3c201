// The tables against the chain on both backends: every kind of state change verifies, and each change made to
// bags, decisions or marks past the store (triggers dropped) is named by table, row, column and both values.
#include <charconv>
#include <string>

#include "screening/audit_chain.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using AuditTablesTest = StoreTest;
UNVEIL_STORE_SUITE(AuditTablesTest);

struct Day {
  BagId suspect = 0;      // suspect at level 1 by alice (two marks), then clear at level 2 by sue
  BagId clear = 0;        // clear at level 1 by bob
  BagId rejected = 0;     // rejected by the loader while bob held it
  BagId held = 0;         // held by carol, renewed
  BagId expired = 0;      // its lease ran out and the sweep returned it
  BagId rejectedNew = 0;  // added as rejected
  DecisionId suspectDecision = 0;
  DecisionId clearDecision = 0;
  DecisionId level2Decision = 0;
};

// Every operation of the store once at least, with marks whose coordinates have no short decimal form.
Day screenADay(ScreeningStore& store) {
  Day day;
  NewBag first = newBag("day-1.nrrd");
  first.metadata.scanner = "CT-3";
  first.metadata.flight = "LH123";
  first.metadata.scanTimeMs = kT0 - 5'000;
  first.metadata.extra = {{"belt", 4}, {"tags", {"x", "y"}}};
  day.suspect = store.addBag(first, systemActor(), kT0).id;
  day.clear = store.addBag(newBag("day-2.nrrd"), systemActor(), kT0 + 1).id;
  day.rejected = store.addBag(newBag("day-3.nrrd"), systemActor(), kT0 + 2).id;
  day.held = store.addBag(newBag("day-4.nrrd"), systemActor(), kT0 + 3).id;
  day.expired = store.addBag(newBag("day-5.nrrd"), systemActor(), kT0 + 4).id;
  day.rejectedNew = store.addRejectedBag(newBag("day-6.nrrd"), "truncated file", systemActor(), kT0 + 5).id;

  const auto a = store.claimNext(screener("alice"), 1, kLeaseMs, kT0 + 100);
  EXPECT_EQ(a->bag.id, day.suspect);
  store.renewLease(a->bag.id, screener("alice"), a->lease.token, kLeaseMs, kT0 + 200);
  day.suspectDecision =
      store
          .decide(a->bag.id, screener("alice"), a->lease.token, Verdict::kSuspect,
                  {mark(1.0 / 3, -2.0 / 7, 9999.999999999998, MarkLabel::kKnife, "blade\tbeside the laptop"),
                   mark(0.1 + 0.2, 123.456789012345678, -0.0)},
                  kT0 + 900)
          .decision.id;
  const auto b = store.claimNext(screener("bob"), 1, kLeaseMs, kT0 + 1'000);
  store.release(b->bag.id, screener("bob"), b->lease.token, kT0 + 1'100);
  const auto b2 = store.claimNext(screener("bob"), 1, kLeaseMs, kT0 + 1'200);
  EXPECT_EQ(b2->bag.id, day.clear);
  day.clearDecision = store.decide(b2->bag.id, screener("bob"), b2->lease.token, Verdict::kClear, {}, kT0 + 1'300)
                          .decision.id;
  const auto b3 = store.claimNext(screener("bob"), 1, kLeaseMs, kT0 + 1'400);
  EXPECT_EQ(b3->bag.id, day.rejected);
  store.rejectBag(b3->bag.id, "the scan no longer loads", systemActor(), kT0 + 1'500);
  const auto c = store.claimNext(screener("carol"), 1, kLeaseMs, kT0 + 1'600);
  EXPECT_EQ(c->bag.id, day.held);
  store.renewLease(c->bag.id, screener("carol"), c->lease.token, kLeaseMs, kT0 + 1'700);
  const auto d = store.claimNext(screener("dave"), 1, 1'000, kT0 + 1'800);
  EXPECT_EQ(d->bag.id, day.expired);
  EXPECT_EQ(store.sweepExpiredLeases(kT0 + 5'000), 1);
  const auto s = store.claimNext(supervisor("sue"), 2, kLeaseMs, kT0 + 6'000);
  EXPECT_EQ(s->bag.id, day.suspect);
  day.level2Decision =
      store.decide(s->bag.id, supervisor("sue"), s->lease.token, Verdict::kClear, {}, kT0 + 7'000).decision.id;
  store.appendAudit({screener("carol"), day.held, "frame.still", {{"pixelSha256", std::string(64, 'a')}}},
                    kT0 + 7'001);
  return day;
}

// The bag.decided record of a decision.
std::int64_t decidedSeq(ScreeningStore& store, BagId bag, DecisionId decision) {
  AuditFilter filter;
  filter.bagId = bag;
  for (const AuditRecord& r : store.listAudit(filter)) {
    if (r.action == kActionBagDecided && nlohmann::json::parse(r.payload).at("decisionId") == decision) return r.seq;
  }
  ADD_FAILURE() << "no bag.decided record of decision " << decision;
  return 0;
}

std::string doubleText(double d) {
  char text[32];
  const auto [end, ec] = std::to_chars(text, text + sizeof text, d);
  return std::string(text, end);
}

RowDifference expectDifference(ScreeningStore& store, const std::string& table, const std::string& row,
                               const std::string& column) {
  const AuditVerification v = store.verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_FALSE(v.badSeq) << "the chain itself is intact: " << v.reason;
  if (!v.difference) {
    ADD_FAILURE() << "no row named: " << v.reason;
    return {};
  }
  EXPECT_EQ(v.difference->table, table) << v.reason;
  EXPECT_EQ(v.difference->row, row) << v.reason;
  EXPECT_EQ(v.difference->column, column) << v.reason;
  EXPECT_NE(v.reason.find(table + " row " + row), std::string::npos) << v.reason;
  return *v.difference;
}

TEST_P(AuditTablesTest, EveryKindOfStateChangeVerifies) {
  screenADay(*store_);
  const AuditVerification v = store_->verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(v.bags, 6);
  EXPECT_EQ(v.decisions, 3);
  EXPECT_EQ(v.marks, 2);
  EXPECT_FALSE(v.difference);
  reopen();
  EXPECT_TRUE(store_->verifyAudit().ok) << "and read back by a new connection";
}

TEST_P(AuditTablesTest, AChangedDecisionVerdictIsNamed) {
  const Day day = screenADay(*store_);
  removeAppendOnlyGuards();
  rawSql("UPDATE decisions SET verdict = 'clear' WHERE id = " + std::to_string(day.suspectDecision));
  const RowDifference d =
      expectDifference(*store_, "decisions", "id " + std::to_string(day.suspectDecision), "verdict");
  EXPECT_EQ(d.tableValue, "\"clear\"");
  EXPECT_EQ(d.chainValue, "\"suspect\"");
  EXPECT_EQ(d.seq, decidedSeq(*store_, day.suspect, day.suspectDecision));
}

TEST_P(AuditTablesTest, AChangedMarkCoordinateIsNamed) {
  const Day day = screenADay(*store_);
  removeAppendOnlyGuards();
  const std::string row = "decision_id " + std::to_string(day.suspectDecision) + ", idx 1";
  rawSql("UPDATE marks SET y_mm = y_mm * 2 WHERE decision_id = " + std::to_string(day.suspectDecision) +
         " AND idx = 1");
  const RowDifference d = expectDifference(*store_, "marks", row, "y_mm");
  EXPECT_EQ(d.tableValue, doubleText(123.456789012345678 * 2));
  EXPECT_EQ(d.chainValue, doubleText(123.456789012345678));
  EXPECT_EQ(d.seq, decidedSeq(*store_, day.suspect, day.suspectDecision));
  rawSql("UPDATE marks SET y_mm = y_mm / 2, label = 'gun' WHERE decision_id = " +
         std::to_string(day.suspectDecision) + " AND idx = 1");
  EXPECT_EQ(expectDifference(*store_, "marks", row, "label").chainValue, "null");
  rawSql("UPDATE marks SET label = NULL WHERE decision_id = " + std::to_string(day.suspectDecision) + " AND idx = 1");
  EXPECT_TRUE(store_->verifyAudit().ok) << "halved back to the same double";
}

TEST_P(AuditTablesTest, AChangedFinalVerdictIsNamedWithoutAnyTriggerDropped) {
  const Day day = screenADay(*store_);
  rawSql("UPDATE bags SET final_verdict = 'suspect' WHERE id = " + std::to_string(day.suspect));
  const RowDifference d = expectDifference(*store_, "bags", "id " + std::to_string(day.suspect), "final_verdict");
  EXPECT_EQ(d.tableValue, "\"suspect\"");
  EXPECT_EQ(d.chainValue, "\"clear\"");
  EXPECT_EQ(d.seq, decidedSeq(*store_, day.suspect, day.level2Decision));
}

TEST_P(AuditTablesTest, ABagPutBackInTheQueueIsNamed) {
  const Day day = screenADay(*store_);
  rawSql("UPDATE bags SET status = 'queued', final_verdict = NULL, decided_ms = NULL WHERE id = " +
         std::to_string(day.clear));
  const RowDifference d = expectDifference(*store_, "bags", "id " + std::to_string(day.clear), "status");
  EXPECT_EQ(d.tableValue, "\"queued\"");
  EXPECT_EQ(d.chainValue, "\"decided\"");
}

TEST_P(AuditTablesTest, OtherBagColumnsAreComparedToo) {
  const Day day = screenADay(*store_);
  const std::string held = std::to_string(day.held);
  const std::string suspect = std::to_string(day.suspect);
  rawSql("UPDATE bags SET lease_expires_ms = lease_expires_ms + 3600000 WHERE id = " + held);
  EXPECT_EQ(expectDifference(*store_, "bags", "id " + held, "lease_expires_ms").tableValue,
            std::to_string(kT0 + 1'700 + kLeaseMs + 3'600'000));
  rawSql("UPDATE bags SET lease_expires_ms = lease_expires_ms - 3600000, holder = 'mallory' WHERE id = " + held);
  EXPECT_EQ(expectDifference(*store_, "bags", "id " + held, "holder").chainValue, "\"carol\"");
  rawSql("UPDATE bags SET holder = 'carol' WHERE id = " + held);
  rawSql("UPDATE bags SET extra_json = '{\"belt\":5,\"tags\":[\"x\",\"y\"]}' WHERE id = " + suspect);
  EXPECT_EQ(expectDifference(*store_, "bags", "id " + suspect, "extra_json").chainValue,
            R"({"belt":4,"tags":["x","y"]})");
  // The same object written in another key order is the same metadata.
  rawSql("UPDATE bags SET extra_json = '{\"tags\":[\"x\",\"y\"],\"belt\":4}' WHERE id = " + suspect);
  EXPECT_TRUE(store_->verifyAudit().ok);
  rawSql("UPDATE bags SET reject_reason = 'fine' WHERE id = " + std::to_string(day.rejected));
  EXPECT_EQ(expectDifference(*store_, "bags", "id " + std::to_string(day.rejected), "reject_reason").chainValue,
            "\"the scan no longer loads\"");
}

TEST_P(AuditTablesTest, DeletedAndAddedRowsAreNamed) {
  const Day day = screenADay(*store_);
  removeAppendOnlyGuards();
  const std::string decision = std::to_string(day.suspectDecision);
  rawSql("CREATE TABLE saved AS SELECT * FROM marks WHERE decision_id = " + decision + " AND idx = 0");
  rawSql("DELETE FROM marks WHERE decision_id = " + decision + " AND idx = 0");
  RowDifference d = expectDifference(*store_, "marks", "decision_id " + decision + ", idx 0", "(row)");
  EXPECT_EQ(d.tableValue, "(no row)");
  EXPECT_NE(d.chainValue.find("\"knife\""), std::string::npos) << d.chainValue;
  rawSql("INSERT INTO marks SELECT * FROM saved; INSERT INTO marks (decision_id, idx, x_mm, y_mm, z_mm, label, note) "
         "VALUES (" + decision + ", 2, 1, 2, 3, 'gun', NULL)");
  d = expectDifference(*store_, "marks", "decision_id " + decision + ", idx 2", "(row)");
  EXPECT_EQ(d.chainValue, "(no record)");
  rawSql("DELETE FROM marks WHERE decision_id = " + decision + " AND idx = 2");
  EXPECT_TRUE(store_->verifyAudit().ok) << "the marks as they were";

  rawSql("DELETE FROM decisions WHERE id = " + std::to_string(day.clearDecision));
  d = expectDifference(*store_, "decisions", "id " + std::to_string(day.clearDecision), "(row)");
  EXPECT_EQ(d.tableValue, "(no row)");
  EXPECT_EQ(d.seq, decidedSeq(*store_, day.clear, day.clearDecision));
}

TEST_P(AuditTablesTest, ADecisionMovedToAnotherBagIsNamed) {
  const Day day = screenADay(*store_);
  removeAppendOnlyGuards();
  rawSql("UPDATE decisions SET bag_id = " + std::to_string(day.held) + " WHERE id = " +
         std::to_string(day.clearDecision));
  const RowDifference d =
      expectDifference(*store_, "decisions", "id " + std::to_string(day.clearDecision), "bag_id");
  EXPECT_EQ(d.tableValue, std::to_string(day.held));
  EXPECT_EQ(d.chainValue, std::to_string(day.clear));
}

TEST_P(AuditTablesTest, ADecisionWithoutItsRecordIsNamed) {
  const Day day = screenADay(*store_);
  // Rows written past the store: a decision for the bag carol holds, and one for a bag that does not exist.
  rawSql("INSERT INTO decisions (bag_id, level, user_name, role, verdict, assigned_ms, decided_ms, duration_ms) "
         "VALUES (" + std::to_string(day.held) + ", 1, 'carol', 'screener', 'clear', 1, 2, 1)");
  RowDifference d = expectDifference(*store_, "decisions", "id 4", "(row)");
  EXPECT_EQ(d.chainValue, "(no record)");
  removeAppendOnlyGuards();
  rawSql("DELETE FROM decisions WHERE id = 4");
  EXPECT_TRUE(store_->verifyAudit().ok);
  if (!postgres()) {  // PostgreSQL's foreign key refuses a decision of no bag; SQLite's is off for other connections
    rawSql("INSERT INTO decisions (bag_id, level, user_name, role, verdict, assigned_ms, decided_ms, duration_ms) "
           "VALUES (99, 1, 'carol', 'screener', 'clear', 1, 2, 1)");
    d = expectDifference(*store_, "decisions", "id 5", "(row)");
    EXPECT_NE(d.tableValue.find("\"bag_id\":99"), std::string::npos) << d.tableValue;
  }
}

TEST_P(AuditTablesTest, ABagRowDeletedOrAddedIsNamed) {
  const Day day = screenADay(*store_);
  // The last bag (no decision) deleted: its records remain, naming it.
  rawSql("DELETE FROM bags WHERE id = " + std::to_string(day.rejectedNew));
  RowDifference d = expectDifference(*store_, "bags", "id " + std::to_string(day.rejectedNew), "(row)");
  EXPECT_EQ(d.tableValue, "(no row)");
  rawSql("INSERT INTO bags (id, created_ms, source, file_path, format, status, level, queued_ms, reject_reason) "
         "VALUES (" + std::to_string(day.rejectedNew) + ", " + std::to_string(kT0 + 5) +
         ", 'inbox', '/var/lib/unveil/bags/day-6.nrrd', 'nrrd', 'rejected', 1, " + std::to_string(kT0 + 5) +
         ", 'truncated file')");
  EXPECT_TRUE(store_->verifyAudit().ok) << "put back as it was";
  rawSql("INSERT INTO bags (created_ms, source, file_path, format, status, level, queued_ms) "
         "VALUES (1, 'inbox', '/smuggled.nrrd', 'nrrd', 'queued', 1, 1)");
  d = expectDifference(*store_, "bags", "id " + std::to_string(day.rejectedNew + 1), "(row)");
  EXPECT_EQ(d.chainValue, "(no record)");
  EXPECT_NE(d.tableValue.find("smuggled"), std::string::npos) << d.tableValue;
}

TEST_P(AuditTablesTest, SwappedRecordsAndAChangedPayloadBreakTheChainFirst) {
  screenADay(*store_);
  removeAppendOnlyGuards();
  // Records 3 and 4 (two bag.added) exchanged, whole, hashes with them.
  rawSql("UPDATE audit SET seq = -3 WHERE seq = 3; UPDATE audit SET seq = 3 WHERE seq = 4; "
         "UPDATE audit SET seq = 4 WHERE seq = -3");
  AuditVerification v = store_->verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_EQ(v.badSeq, 3) << v.reason;
  EXPECT_FALSE(v.difference);
  rawSql("UPDATE audit SET seq = -3 WHERE seq = 3; UPDATE audit SET seq = 3 WHERE seq = 4; "
         "UPDATE audit SET seq = 4 WHERE seq = -3");
  ASSERT_TRUE(store_->verifyAudit().ok);
  rawSql("UPDATE audit SET payload = replace(payload, '\"verdict\":\"suspect\"', '\"verdict\":\"clear\"') "
         "WHERE action = 'bag.decided'");
  v = store_->verifyAudit();
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(v.badSeq) << v.reason;
  EXPECT_NE(v.reason.find("changed"), std::string::npos) << v.reason;
}

// More bags than one page of the table pass: a change in a later page, and a record of a bag past the last row.
TEST_P(AuditTablesTest, LaterPagesAreComparedToo) {
  constexpr int kBags = 1'100;
  for (int i = 0; i < kBags; ++i) store_->addBag(newBag("page-" + std::to_string(i)), systemActor(), kT0 + i);
  const auto c = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10'000);
  store_->decide(c->bag.id, screener("alice"), c->lease.token, Verdict::kSuspect, {mark(1, 2, 3)}, kT0 + 10'001);
  AuditVerification v = store_->verifyAudit();
  ASSERT_TRUE(v.ok) << v.reason;
  EXPECT_EQ(v.bags, kBags);
  rawSql("UPDATE bags SET format = 'mha' WHERE id = 1077");
  expectDifference(*store_, "bags", "id 1077", "format");
  rawSql("UPDATE bags SET format = 'nrrd' WHERE id = 1077; DELETE FROM bags WHERE id = " + std::to_string(kBags));
  EXPECT_EQ(expectDifference(*store_, "bags", "id " + std::to_string(kBags), "(row)").tableValue, "(no row)");
}

TEST_P(AuditTablesTest, TheHeadIsTheLastRecord) {
  AuditHead head = store_->auditHead();
  EXPECT_EQ(head.seq, 0);
  EXPECT_EQ(head.hash, kGenesisHash);
  EXPECT_FALSE(head.timeMs);
  screenADay(*store_);
  head = store_->auditHead();
  const AuditVerification v = store_->verifyAudit();
  EXPECT_EQ(head.seq, v.headSeq);
  EXPECT_EQ(head.hash, v.headHash);
  EXPECT_EQ(head.timeMs, kT0 + 7'001);
  AuditFilter last;
  last.afterSeq = head.seq - 1;
  EXPECT_EQ(head.hash, store_->listAudit(last).at(0).hash);
}

}  // namespace
}  // namespace unveil::screening::testing
