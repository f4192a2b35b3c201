// The replay of one bag's records against its rows, without a database: exact numbers, records it cannot read,
// a decision found under another bag, and the sentence that names a difference.
#include <gtest/gtest.h>

#include <cmath>

#include "screening/audit_chain.h"
#include "screening/audit_tables.h"

namespace unveil::screening::detail {
namespace {

using nlohmann::json;

constexpr TimeMs kT0 = 1'765'000'000'000;

AuditRecord record(std::int64_t seq, TimeMs timeMs, const std::string& user, const std::string& role,
                   std::string_view action, const json& payload) {
  AuditRecord r;
  r.seq = seq;
  r.timeMs = timeMs;
  r.user = user;
  r.role = role;
  r.bagId = 7;
  r.action = std::string(action);
  r.payload = payload.dump();
  return r;
}

// Bag 7 added, taken by sam, decided suspect with one mark at (x, 2, 3): the records and the rows they imply.
std::vector<AuditRecord> suspectRecords(double x) {
  return {record(1, kT0, "loader", "system", kActionBagAdded,
                 {{"source", "inbox"}, {"filePath", "/b/7.nrrd"}, {"format", "nrrd"}, {"metadata", json::object()}}),
          record(2, kT0 + 10, "sam", "screener", kActionBagAssigned, {{"level", 1}, {"leaseExpiresMs", kT0 + 60'010}}),
          record(3, kT0 + 20, "sam", "screener", "frame.still", {{"pixelSha256", "ab"}}),
          record(4, kT0 + 30, "sam", "screener", kActionBagDecided,
                 {{"decisionId", 5},
                  {"level", 1},
                  {"verdict", "suspect"},
                  {"durationMs", 20},
                  {"marks", json::array({{{"pointMm", {x, 2.0, 3.0}}, {"label", "knife"}}})},
                  {"next", "level2"}})};
}

BagRows suspectRows(double x) {
  BagRows rows;
  rows.id = 7;
  Bag bag;
  bag.id = 7;
  bag.createdMs = kT0;
  bag.source = BagSource::kInbox;
  bag.filePath = "/b/7.nrrd";
  bag.format = "nrrd";
  bag.status = BagStatus::kQueued;
  bag.level = 2;
  bag.queuedMs = kT0 + 30;
  rows.bag = bag;
  StoredDecision d;
  d.decision = {5, 7, 1, "sam", Role::kScreener, Verdict::kSuspect, kT0 + 10, kT0 + 30, 20, {}};
  Mark m;
  m.pointMm = {x, 2.0, 3.0};
  m.label = MarkLabel::kKnife;
  d.marks.push_back({0, m});
  rows.decisions.push_back(d);
  return rows;
}

const DecisionLookup kNowhere = [](DecisionId) { return std::optional<Decision>(); };

TEST(AuditTablesTest, RowsAsTheRecordsSayAgree) {
  EXPECT_FALSE(compareBagWithChain(suspectRows(1.5), suspectRecords(1.5), kNowhere));
}

TEST(AuditTablesTest, NumbersCompareExactlyAndMinusZeroIsZero) {
  const double x = 1.0 / 3;
  const auto d = compareBagWithChain(suspectRows(std::nextafter(x, 1.0)), suspectRecords(x), kNowhere);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->table, "marks");
  EXPECT_EQ(d->row, "decision_id 5, idx 0");
  EXPECT_EQ(d->column, "x_mm");
  EXPECT_EQ(d->tableValue, "0.33333333333333337");
  EXPECT_EQ(d->chainValue, "0.3333333333333333");
  EXPECT_EQ(d->seq, 4);
  EXPECT_FALSE(compareBagWithChain(suspectRows(0.0), suspectRecords(-0.0), kNowhere));
}

TEST(AuditTablesTest, ARecordTheReplayCannotReadIsADifference) {
  auto records = suspectRecords(1.5);
  records[3].payload = json{{"decisionId", 5}, {"level", 1}, {"durationMs", 20}, {"marks", json::array()},
                            {"next", "level2"}}.dump();
  auto d = compareBagWithChain(suspectRows(1.5), records, kNowhere);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->column, "(record)");
  EXPECT_EQ(d->seq, 4);
  EXPECT_NE(d->chainValue.find("no verdict"), std::string::npos) << d->chainValue;
  records = suspectRecords(1.5);
  std::swap(records[0], records[1]);
  d = compareBagWithChain(suspectRows(1.5), records, kNowhere);
  ASSERT_TRUE(d);
  EXPECT_NE(d->chainValue.find("before the bag's bag.added"), std::string::npos) << d->chainValue;
  records = suspectRecords(1.5);
  records[0].payload = "not json";
  ASSERT_TRUE(d = compareBagWithChain(suspectRows(1.5), records, kNowhere));
  EXPECT_EQ(d->seq, 1);
}

TEST(AuditTablesTest, ADecisionUnderAnotherBagIsNamedByItsBagId) {
  BagRows rows = suspectRows(1.5);
  Decision moved = rows.decisions[0].decision;
  moved.bagId = 9;
  rows.decisions.clear();
  const auto d = compareBagWithChain(rows, suspectRecords(1.5), [&](DecisionId id) {
    return id == 5 ? std::optional<Decision>(moved) : std::nullopt;
  });
  ASSERT_TRUE(d);
  EXPECT_EQ(d->table, "decisions");
  EXPECT_EQ(d->column, "bag_id");
  EXPECT_EQ(d->tableValue, "9");
  EXPECT_EQ(d->chainValue, "7");
  const auto gone = compareBagWithChain(rows, suspectRecords(1.5), kNowhere);
  ASSERT_TRUE(gone);
  EXPECT_EQ(gone->column, "(row)");
  EXPECT_EQ(gone->tableValue, "(no row)");
}

TEST(AuditTablesTest, TheBagRowComesFirstAndTheSentenceNamesEverything) {
  BagRows rows = suspectRows(1.5);
  rows.bag->level = 1;
  rows.decisions[0].decision.verdict = Verdict::kClear;
  const auto d = compareBagWithChain(rows, suspectRecords(1.5), kNowhere);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->table, "bags");
  EXPECT_EQ(d->column, "level");
  EXPECT_EQ(describeDifference(*d), "bags row id 7, column level: the table holds 1, the chain holds 2 (record 4)");
  rows.bag->level = 2;
  const auto v = compareBagWithChain(rows, suspectRecords(1.5), kNowhere);
  ASSERT_TRUE(v);
  EXPECT_EQ(describeDifference(*v),
            "decisions row id 5, column verdict: the table holds \"clear\", the chain holds \"suspect\" (record 4)");
  rows.bag.reset();
  rows.decisions.clear();
  EXPECT_EQ(describeDifference(*compareBagWithChain(rows, suspectRecords(1.5), kNowhere)),
            "bags row id 7 is missing from the table; the chain (record 1) has it: "
            "{\"file_path\":\"/b/7.nrrd\",\"level\":2,\"status\":\"queued\"}");
}

}  // namespace
}  // namespace unveil::screening::detail
