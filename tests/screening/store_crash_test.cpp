// kill -9 of a process in the middle of writing decisions and audit records (both backends): on reopening, every
// commit it reported is there, the chain verifies, and the bags it held return to the queue after their lease.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <sstream>
#include <string>

#include "screening/audit_chain.h"
#include "screening/store_factory.h"
#include "tests/screening/store_test_util.h"

namespace unveil::screening::testing {
namespace {

using CrashStoreTest = StoreTest;
UNVEIL_STORE_SUITE(CrashStoreTest);

// The child reports each commit only after the call returned, so everything reported was committed.
constexpr int kReportsBeforeKill = 40;
constexpr auto kChildTimeout = std::chrono::seconds(60);
constexpr std::int64_t kHeldLeaseMs = 30'000;

void report(int fd, const std::string& line) {
  const std::string text = line + "\n";
  if (write(fd, text.data(), text.size()) != static_cast<ssize_t>(text.size())) _exit(3);
}

[[noreturn]] void writeUntilKilled(const std::string& spec, int fd) {
  try {
    auto store = openStore(spec);
    store->addBag(newBag("held.nrrd"), systemActor(), kT0);
    const auto held = store->claimNext(screener("holder"), 1, kHeldLeaseMs, kT0);
    report(fd, "held " + std::to_string(held->bag.id));
    for (int i = 1;; ++i) {
      const TimeMs t = kT0 + i;
      const Bag bag = store->addBag(newBag("crash-" + std::to_string(i) + ".nrrd"), systemActor(), t);
      const auto claim = store->claimNext(screener("worker"), 1, kHeldLeaseMs, t);
      // Half the time the worker is killed holding its bag; the other half it decides and records a frame.
      const Verdict verdict = i % 2 == 0 ? Verdict::kSuspect : Verdict::kClear;
      std::vector<Mark> marks;
      if (verdict == Verdict::kSuspect) marks.push_back(mark(i, 2.5, -3, MarkLabel::kLiquid));
      const auto out = store->decide(claim->bag.id, screener("worker"), claim->lease.token, verdict, marks, t);
      const auto record = store->appendAudit({screener("worker"), bag.id, "frame.still", {{"frame", i}}}, t);
      report(fd, "decided " + std::to_string(bag.id) + " " + std::to_string(out.decision.id) + " " +
                     std::to_string(record.seq));
    }
  } catch (const std::exception& e) {
    report(fd, std::string("error ") + e.what());
  }
  _exit(2);
}

TEST_P(CrashStoreTest, KillNineLosesNoCommittedDecisionOrAuditRecord) {
  store_.reset();  // nothing open across the fork
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(fds[0]);
    writeUntilKilled(spec_, fds[1]);
  }
  close(fds[1]);
  std::string text;
  int decided = 0;
  const auto deadline = std::chrono::steady_clock::now() + kChildTimeout;
  char buffer[4096];
  while (decided < kReportsBeforeKill && std::chrono::steady_clock::now() < deadline) {
    const ssize_t n = read(fds[0], buffer, sizeof buffer);
    if (n <= 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    decided = 0;
    for (std::size_t p = text.find("decided "); p != std::string::npos; p = text.find("decided ", p + 1)) ++decided;
  }
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the writer ended by itself: " << text;
  // Lines written before the kill are still in the pipe.
  for (ssize_t n; (n = read(fds[0], buffer, sizeof buffer)) > 0;) text.append(buffer, static_cast<std::size_t>(n));
  close(fds[0]);
  ASSERT_EQ(text.find("error"), std::string::npos) << text;
  ASSERT_GE(decided, kReportsBeforeKill) << text;

  reopen();
  std::istringstream lines(text);
  std::string word;
  BagId heldBag = 0;
  int checked = 0;
  std::int64_t lastSeq = 0;
  while (lines >> word) {
    if (word == "held") {
      lines >> heldBag;
      continue;
    }
    BagId bag = 0;
    DecisionId decision = 0;
    std::int64_t seq = 0;
    if (!(lines >> bag >> decision >> seq)) break;  // a line cut by the kill
    const auto found = store_->getBag(bag);
    ASSERT_TRUE(found) << "bag " << bag;
    EXPECT_TRUE(found->status == BagStatus::kDecided || (found->status == BagStatus::kQueued && found->level == 2))
        << "bag " << bag;
    DecisionFilter f;
    f.bagId = bag;
    const auto ds = store_->listDecisions(f).decisions;
    ASSERT_EQ(ds.size(), 1u) << "bag " << bag;
    EXPECT_EQ(ds[0].id, decision);
    AuditFilter a;
    a.afterSeq = seq - 1;
    a.limit = 1;
    const auto records = store_->listAudit(a);
    ASSERT_EQ(records.size(), 1u);
    EXPECT_EQ(records[0].seq, seq);
    EXPECT_EQ(records[0].action, "frame.still");
    EXPECT_EQ(records[0].bagId, bag);
    lastSeq = seq;
    ++checked;
  }
  EXPECT_GE(checked, kReportsBeforeKill);
  const AuditVerification v = store_->verifyAudit();
  EXPECT_TRUE(v.ok) << v.reason;
  EXPECT_GE(v.headSeq, lastSeq);

  // The held bag (and the worker's, if it died holding one) stay assigned until their lease ends, then return.
  ASSERT_GT(heldBag, 0);
  EXPECT_EQ(store_->getBag(heldBag)->status, BagStatus::kAssigned);
  EXPECT_EQ(store_->sweepExpiredLeases(kT0 + kHeldLeaseMs - 1), 0);
  EXPECT_GE(store_->sweepExpiredLeases(kT0 + 10'000'000), 1);
  EXPECT_EQ(store_->getBag(heldBag)->status, BagStatus::kQueued);
  EXPECT_TRUE(store_->listHoldings().empty());
  EXPECT_TRUE(store_->verifyAudit().ok);
}

}  // namespace
}  // namespace unveil::screening::testing
