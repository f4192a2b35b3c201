// Decisions on both backends: the two levels, four eyes, holders only, hostile marks, and the supervisor's queries.
#include <cmath>
#include <limits>
#include <string>

#include "screening/audit_chain.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using DecisionStoreTest = StoreTest;
UNVEIL_STORE_SUITE(DecisionStoreTest);

TEST_P(DecisionStoreTest, ClearAtLevelOneIsFinalAndTimed) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 1'000);
  const DecisionOutcome out =
      store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 8'500);
  EXPECT_EQ(out.decision.durationMs, 7'500);
  EXPECT_EQ(out.decision.assignedMs, kT0 + 1'000);
  EXPECT_EQ(out.decision.decidedMs, kT0 + 8'500);
  EXPECT_EQ(out.decision.level, 1);
  EXPECT_EQ(out.bag.status, BagStatus::kDecided);
  EXPECT_EQ(out.bag.finalVerdict, Verdict::kClear);
  EXPECT_EQ(out.bag.decidedMs, kT0 + 8'500);
  EXPECT_FALSE(out.bag.holder);
  const auto last = store_->listAudit({}).back();
  EXPECT_EQ(last.action, kActionBagDecided);
  const auto payload = nlohmann::json::parse(last.payload);
  EXPECT_EQ(payload.at("verdict"), "clear");
  EXPECT_EQ(payload.at("next"), "final");
  EXPECT_EQ(payload.at("durationMs"), 7'500);
  EXPECT_EQ(payload.at("decisionId"), out.decision.id);
  expectStoreError(
      StoreErrorCode::kAlreadyDecided,
      [&] { store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 9'000); },
      "already decided");
  EXPECT_EQ(store_->listDecisions({}).decisions.size(), 1u);
}

TEST_P(DecisionStoreTest, SuspectAtLevelOneGoesToLevelTwoWhichDecidesFinally) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 10);
  const std::vector<Mark> marks{mark(123.456789012345, -0.001, 987.5, MarkLabel::kKnife, "blade in the lid"),
                                mark(1e-9, 9999.999, -10'000, std::nullopt, "ceramic? 東京 — see the handle")};
  const auto level1 = store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kSuspect, marks, kT0 + 20);
  EXPECT_EQ(level1.bag.status, BagStatus::kQueued);
  EXPECT_EQ(level1.bag.level, 2);
  EXPECT_EQ(level1.bag.queuedMs, kT0 + 20);
  EXPECT_FALSE(level1.bag.finalVerdict);
  EXPECT_FALSE(store_->claimNext(screener("bob"), 1, kLeaseMs, kT0 + 30));
  EXPECT_EQ(store_->queueCounts().level2.queued, 1);

  const auto l2 = store_->claimNext(supervisor("sue"), 2, kLeaseMs, kT0 + 40);
  ASSERT_TRUE(l2);
  EXPECT_EQ(l2->bag.id, a.id);
  const auto final = store_->decide(a.id, supervisor("sue"), l2->lease.token, Verdict::kSuspect,
                                    {mark(120, 0, 980, MarkLabel::kKnife)}, kT0 + 100);
  EXPECT_EQ(final.bag.status, BagStatus::kDecided);
  EXPECT_EQ(final.bag.finalVerdict, Verdict::kSuspect);
  EXPECT_EQ(final.decision.level, 2);
  EXPECT_EQ(final.decision.durationMs, 60);

  DecisionFilter byBag;
  byBag.bagId = a.id;
  const auto decisions = store_->listDecisions(byBag).decisions;
  ASSERT_EQ(decisions.size(), 2u);
  EXPECT_EQ(decisions[0].user, "alice");
  EXPECT_EQ(decisions[0].verdict, Verdict::kSuspect);
  ASSERT_EQ(decisions[0].marks.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(decisions[0].marks[i].pointMm, marks[i].pointMm) << "exact doubles, mark " << i;
    EXPECT_EQ(decisions[0].marks[i].label, marks[i].label);
    EXPECT_EQ(decisions[0].marks[i].note, marks[i].note);
  }
  EXPECT_EQ(decisions[1].user, "sue");
  EXPECT_EQ(decisions[1].role, Role::kSupervisor);
  ASSERT_EQ(decisions[1].marks.size(), 1u);
  expectStoreError(
      StoreErrorCode::kAlreadyDecided,
      [&] { store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 200); }, "level 1");
}

// Coming back to a bag one has decided names the level of one's own decision and where the bag is now: the
// level-1 screener's, then the level-2 decider's after the final verdict (which said "level 1" before).
TEST_P(DecisionStoreTest, AlreadyDecidedNamesTheLevelOfOnesOwnDecision) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto l1 = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 1);
  store_->decide(a.id, screener("alice"), l1->lease.token, Verdict::kSuspect, {mark(1, 2, 3, MarkLabel::kKnife)}, kT0 + 2);
  const auto again = [&](const Actor& who, const std::string& token) {
    return [&, who, token] { store_->decide(a.id, who, token, Verdict::kClear, {}, kT0 + 100); };
  };
  std::string message = expectStoreError(StoreErrorCode::kAlreadyDecided, again(screener("alice"), l1->lease.token));
  EXPECT_NE(message.find("at level 1 (suspect); it went on to level 2"), std::string::npos) << message;

  const auto l2 = store_->claimNext(supervisor("sue"), 2, kLeaseMs, kT0 + 3);
  ASSERT_TRUE(l2);
  store_->decide(a.id, supervisor("sue"), l2->lease.token, Verdict::kClear, {}, kT0 + 4);
  message = expectStoreError(StoreErrorCode::kAlreadyDecided, again(supervisor("sue"), l2->lease.token));
  EXPECT_NE(message.find("at level 2 (clear); it is decided (clear)"), std::string::npos) << message;
  EXPECT_EQ(message.find("level 1"), std::string::npos) << message;
  message = expectStoreError(StoreErrorCode::kAlreadyDecided, again(screener("alice"), l1->lease.token));
  EXPECT_NE(message.find("at level 1 (suspect); it is decided (clear)"), std::string::npos) << message;
  EXPECT_EQ(store_->listDecisions({}).decisions.size(), 2u);
}

TEST_P(DecisionStoreTest, LevelTwoNeverGoesBackToTheLevelOneScreener) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(level2("dave"), 1, kLeaseMs, kT0 + 1);
  store_->decide(a.id, level2("dave"), claim->lease.token, Verdict::kSuspect, {mark(1, 2, 3, MarkLabel::kIed)},
                 kT0 + 2);
  EXPECT_FALSE(store_->claimNext(level2("dave"), 2, kLeaseMs, kT0 + 3));
  const auto erin = store_->claimNext(level2("erin"), 2, kLeaseMs, kT0 + 4);
  ASSERT_TRUE(erin);
  EXPECT_EQ(erin->bag.id, a.id);
  expectStoreError(
      StoreErrorCode::kAlreadyDecided,
      [&] { store_->decide(a.id, level2("dave"), claim->lease.token, Verdict::kClear, {}, kT0 + 5); }, "level 1");
  store_->decide(a.id, level2("erin"), erin->lease.token, Verdict::kClear, {}, kT0 + 6);
  EXPECT_EQ(store_->getBag(a.id)->finalVerdict, Verdict::kClear);
}

TEST_P(DecisionStoreTest, OnlyTheHolderDecidesAndOnlyWhileTheLeaseLasts) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(screener("alice"), 1, 5'000, kT0);
  const auto before = auditCount(*store_);
  expectStoreError(
      StoreErrorCode::kLeaseLost,
      [&] { store_->decide(a.id, screener("bob"), claim->lease.token, Verdict::kClear, {}, kT0 + 1); },
      "another screener");
  expectStoreError(
      StoreErrorCode::kLeaseLost,
      [&] { store_->decide(a.id, screener("alice"), "not-the-token", Verdict::kClear, {}, kT0 + 1); }, "token");
  expectStoreError(
      StoreErrorCode::kLeaseExpired,
      [&] { store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 5'000); },
      "expired");
  expectStoreError(
      StoreErrorCode::kUnknownBag,
      [&] { store_->decide(a.id + 7, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 1); },
      std::to_string(a.id + 7));
  expectStoreError(StoreErrorCode::kUnknownBag,
                   [&] { store_->decide(-1, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 1); });
  EXPECT_EQ(auditCount(*store_), before);
  EXPECT_TRUE(store_->listDecisions({}).decisions.empty());
  EXPECT_EQ(store_->getBag(a.id)->status, BagStatus::kAssigned);
  // An unassigned bag has no holder at all.
  const Bag b = store_->addBag(newBag("b.nrrd"), systemActor(), kT0 + 10);
  expectStoreError(
      StoreErrorCode::kLeaseLost,
      [&] { store_->decide(b.id, screener("alice"), claim->lease.token, Verdict::kClear, {}, kT0 + 11); }, "queue");
}

TEST_P(DecisionStoreTest, HostileMarksAreRefusedAndChangeNothing) {
  const Bag a = store_->addBag(newBag("a.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0);
  const auto before = auditCount(*store_);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* what;
    Verdict verdict;
    std::vector<Mark> marks;
    const char* message;
  };
  std::vector<Case> cases{
      {"NaN", Verdict::kSuspect, {mark(nan, 0, 0)}, "finite"},
      {"infinity", Verdict::kSuspect, {mark(0, inf, 0)}, "finite"},
      {"minus infinity", Verdict::kSuspect, {mark(0, 0, -inf)}, "finite"},
      {"too far", Verdict::kSuspect, {mark(0, 0, kMaxMarkCoordinateMm + 0.5)}, "outside"},
      {"too far negative", Verdict::kSuspect, {mark(-1e300, 0, 0)}, "outside"},
      {"unknown label", Verdict::kSuspect, {mark(1, 1, 1, static_cast<MarkLabel>(17))}, "label"},
      {"long note",
       Verdict::kSuspect,
       {mark(1, 1, 1, MarkLabel::kGun, std::string(kMaxMarkNoteBytes + 1, 'n'))},
       "note"},
      {"note not UTF-8", Verdict::kSuspect, {mark(1, 1, 1, MarkLabel::kGun, std::string("\xc3\x28"))}, "UTF-8"},
      {"note with NUL", Verdict::kSuspect, {mark(1, 1, 1, MarkLabel::kGun, std::string("a\0b", 3))}, "control"},
      {"suspect without marks", Verdict::kSuspect, {}, "at least one"},
      {"clear with a mark", Verdict::kClear, {mark(1, 1, 1)}, "no marks"},
      {"too many marks", Verdict::kSuspect, std::vector<Mark>(kMaxMarksPerDecision + 1, mark(1, 1, 1)), "at most"},
      {"second of two bad", Verdict::kSuspect, {mark(1, 1, 1), mark(1, nan, 1)}, "mark 1"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    expectStoreError(
        StoreErrorCode::kInvalidMark,
        [&] { store_->decide(a.id, screener("alice"), claim->lease.token, c.verdict, c.marks, kT0 + 1); }, c.message);
  }
  expectStoreError(StoreErrorCode::kInvalidInput, [&] {
    store_->decide(a.id, screener("alice"), claim->lease.token, static_cast<Verdict>(5), {}, kT0 + 1);
  });
  EXPECT_EQ(auditCount(*store_), before);
  EXPECT_TRUE(store_->listDecisions({}).decisions.empty());
  EXPECT_EQ(store_->getBag(a.id)->status, BagStatus::kAssigned);
  // The lease is intact and the limits themselves are allowed.
  std::vector<Mark> most(kMaxMarksPerDecision, mark(kMaxMarkCoordinateMm, -kMaxMarkCoordinateMm, 0, MarkLabel::kLiquid,
                                                    std::string(kMaxMarkNoteBytes, 'n')));
  const auto out = store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kSuspect, most, kT0 + 2);
  EXPECT_EQ(out.decision.marks.size(), kMaxMarksPerDecision);
  DecisionFilter f;
  f.bagId = a.id;
  EXPECT_EQ(store_->listDecisions(f).decisions.at(0).marks.size(), kMaxMarksPerDecision);
}

// Every label the wire names (protocol/screening_vocabulary.h) is one the store's tables take, and reads back: the
// schema's CHECK lists the same words.
TEST_P(DecisionStoreTest, EveryWireLabelIsStoredAndReadBack) {
  const Bag a = store_->addBag(newBag("labels.nrrd"), systemActor(), kT0);
  const auto claim = store_->claimNext(screener("alice"), 1, kLeaseMs, kT0 + 1);
  std::vector<Mark> marks;
  for (std::size_t i = 0; i < protocol::kMarkLabelNames.size(); ++i) {
    marks.push_back(mark(static_cast<double>(i), 0, 0, static_cast<MarkLabel>(i)));
  }
  store_->decide(a.id, screener("alice"), claim->lease.token, Verdict::kSuspect, marks, kT0 + 2);
  DecisionFilter f;
  f.bagId = a.id;
  const auto stored = store_->listDecisions(f).decisions.at(0).marks;
  ASSERT_EQ(stored.size(), marks.size());
  for (std::size_t i = 0; i < marks.size(); ++i) {
    EXPECT_EQ(stored[i].pointMm[0], static_cast<double>(i));
    EXPECT_EQ(stored[i].label, marks[i].label) << protocol::kMarkLabelNames[i];
  }
}

// Four bags through both levels by three screeners and a supervisor, then every supervisor query on them.
TEST_P(DecisionStoreTest, SupervisorQueriesSeeQueuesHoldingsDecisionsAndFigures) {
  std::vector<BagId> ids;
  for (int i = 0; i < 5; ++i) ids.push_back(store_->addBag(newBag("q" + std::to_string(i)), systemActor(), kT0 + i).id);
  auto decideNext = [&](const Actor& who, int level, Verdict v, TimeMs at, std::int64_t tookMs) {
    const auto c = store_->claimNext(who, level, kLeaseMs, at);
    EXPECT_TRUE(c);
    std::vector<Mark> marks;
    if (v == Verdict::kSuspect) marks.push_back(mark(10, 20, 30, MarkLabel::kOther));
    return store_->decide(c->bag.id, who, c->lease.token, v, marks, at + tookMs).decision;
  };
  const TimeMs t = kT0 + 100'000;
  decideNext(screener("alice"), 1, Verdict::kClear, t, 4'000);                      // ids[0]
  decideNext(screener("alice"), 1, Verdict::kSuspect, t + 10'000, 9'000);           // ids[1] -> level 2
  decideNext(screener("bob"), 1, Verdict::kSuspect, t + 20'000, 2'000);             // ids[2] -> level 2
  decideNext(supervisor("sue"), 2, Verdict::kClear, t + 30'000, 30'000);            // ids[1] final clear
  const auto held = store_->claimNext(screener("carol"), 1, kLeaseMs, t + 70'000);  // ids[3] held

  const QueueCounts counts = store_->queueCounts();
  EXPECT_EQ(counts.level1.queued, 1);
  EXPECT_EQ(counts.level1.assigned, 1);
  EXPECT_EQ(counts.level1.oldestQueuedMs, kT0 + 4);
  EXPECT_EQ(counts.level2.queued, 1);
  EXPECT_EQ(counts.level2.oldestQueuedMs, t + 22'000);
  EXPECT_EQ(counts.level2.assigned, 0);
  EXPECT_EQ(counts.decidedClear, 2);
  EXPECT_EQ(counts.decidedSuspect, 0);

  const auto holdings = store_->listHoldings();
  ASSERT_EQ(holdings.size(), 1u);
  EXPECT_EQ(holdings[0].bagId, ids[3]);
  EXPECT_EQ(holdings[0].holder.user, "carol");
  EXPECT_EQ(holdings[0].holder.assignedMs, t + 70'000);
  EXPECT_EQ(holdings[0].holder.leaseExpiresMs, held->lease.expiresMs);

  DecisionFilter byAlice;
  byAlice.user = "alice";
  const auto alice = store_->listDecisions(byAlice).decisions;
  ASSERT_EQ(alice.size(), 2u);
  EXPECT_EQ(alice[0].bagId, ids[0]);
  EXPECT_EQ(alice[1].bagId, ids[1]);
  EXPECT_EQ(alice[1].marks.size(), 1u);
  DecisionFilter window;
  window.fromMs = t + 10'000;
  window.toMs = t + 22'000;  // bob's decision at exactly t + 22'000 is outside [from, to)
  const auto inWindow = store_->listDecisions(window).decisions;
  ASSERT_EQ(inWindow.size(), 1u);
  EXPECT_EQ(inWindow[0].user, "alice");
  DecisionFilter suspects;
  suspects.verdict = Verdict::kSuspect;
  suspects.level = 1;
  EXPECT_EQ(store_->listDecisions(suspects).decisions.size(), 2u);
  DecisionFilter paged;
  paged.limit = 3;
  const auto page1 = store_->listDecisions(paged);
  ASSERT_EQ(page1.decisions.size(), 3u);
  ASSERT_TRUE(page1.nextAfterId);
  paged.afterId = page1.nextAfterId;
  const auto page2 = store_->listDecisions(paged);
  ASSERT_EQ(page2.decisions.size(), 1u);
  EXPECT_FALSE(page2.nextAfterId);
  EXPECT_EQ(page2.decisions[0].user, "sue");

  const auto history = store_->bagHistory(ids[1]);
  ASSERT_TRUE(history);
  EXPECT_EQ(history->bag.finalVerdict, Verdict::kClear);
  ASSERT_EQ(history->decisions.size(), 2u);
  std::vector<std::string> actions;
  for (const auto& r : history->audit) actions.push_back(r.action);
  EXPECT_EQ(actions,
            (std::vector<std::string>{"bag.added", "bag.assigned", "bag.decided", "bag.assigned", "bag.decided"}));
  EXPECT_FALSE(history->auditTruncated);
  EXPECT_FALSE(store_->bagHistory(9999));

  const auto figures = store_->screenerFigures(t, t + 1'000'000);
  ASSERT_EQ(figures.size(), 3u);
  EXPECT_EQ(figures[0].user, "alice");
  EXPECT_EQ(figures[0].decisions, 2);
  EXPECT_EQ(figures[0].clear, 1);
  EXPECT_EQ(figures[0].suspect, 1);
  EXPECT_EQ(figures[0].totalDurationMs, 13'000);
  EXPECT_EQ(figures[0].maxDurationMs, 9'000);
  EXPECT_EQ(figures[1].user, "bob");
  EXPECT_EQ(figures[2].user, "sue");
  EXPECT_EQ(figures[2].level, 2);
  EXPECT_EQ(figures[2].totalDurationMs, 30'000);
  EXPECT_TRUE(store_->screenerFigures(t + 1'000'000, t + 2'000'000).empty());
}

}  // namespace
}  // namespace unveil::screening::testing
