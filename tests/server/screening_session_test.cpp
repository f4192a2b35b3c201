// A session's hold on a bag (session/screening_session.h) driven directly, without a socket: the order of a
// decision after the view commands before it, one bag command at a time, lease renewal and its loss.
#include <gtest/gtest.h>

#include <chrono>
#include <memory>

#include <nlohmann/json.hpp>

#include "protocol/screening_messages.h"
#include "screening/screening_store.h"
#include "server/server.h"
#include "server_test_util.h"
#include "session/screening_service.h"
#include "session/screening_session.h"

namespace unveil::server {
namespace {

using json = nlohmann::json;
using session::ScreeningSession;
using Kind = ScreeningSession::Admission::Kind;

const session::Identity kAlice{"alice", session::Role::kScreener};

protocol::BagCommand nextCommand(std::uint64_t id) {
  return protocol::BagCommand{id, protocol::NextBagRequest{}};
}

protocol::BagCommand decideCommand(std::uint64_t id, screening::Verdict verdict) {
  protocol::DecisionRequest decision;
  decision.verdict = verdict;
  return protocol::BagCommand{id, decision};
}

class ScreeningSessionTest : public ::testing::Test {
 protected:
  ScreeningSessionTest() : dir_("screening-session") {
    ServerConfig c = testing::smallServerConfig();
    c.demoSize = 0;
    c.screening.storeSpec = "sqlite:" + (dir_.path() / "state" / "screening.db").string();
    c.screening.uploadDir = dir_.path() / "state" / "bags";
    c.screening.inboxPoll = std::chrono::hours(1);
    c.screening.sweepInterval = std::chrono::hours(1);
    server_ = std::make_unique<Server>(std::move(c));
    server_->start();
  }
  session::ScreeningService& service() { return *server_->screening(); }
  void upload(int bags) {
    for (int i = 0; i < bags; ++i) {
      service().uploadBag(testing::makeNrrdBytes(8), "nrrd", screening::BagMetadata{}, session::anonymousIdentity());
    }
  }
  static std::int64_t nowMs() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
  // The session delivers `frames` frames of its held bag, the last `lensFrames` of them with the lens open.
  static void showHeldBag(ScreeningSession& session, int frames, int lensFrames = 0) {
    const std::string volume = session::ScreeningService::volumeIdFor(session.held()->id);
    for (int i = 0; i < frames; ++i) session.frameDelivered(volume, i >= frames - lensFrames, nowMs());
  }
  // Admits and runs a command at once, as the transport does on an idle session.
  ScreeningSession::Outcome runNow(ScreeningSession& session, protocol::BagCommand command) {
    ScreeningSession::Admission admitted = session.admit(std::move(command), session::ViewProgress{});
    EXPECT_EQ(admitted.kind, Kind::kRun) << admitted.errorText;
    ScreeningSession::Outcome outcome = session.execute(admitted);
    session.complete(outcome);
    return outcome;
  }

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
};

TEST_F(ScreeningSessionTest, ADecisionWaitsForTheStepHoldingTheViewCommandsSentBeforeIt) {
  upload(2);
  ScreeningSession session(&service(), kAlice);
  const ScreeningSession::Outcome taken = runNow(session, nextCommand(1));
  ASSERT_FALSE(taken.error) << taken.replyText;
  ASSERT_TRUE(session.held());
  const json bagReply = json::parse(taken.replyText);
  EXPECT_EQ(bagReply["type"], "bag");
  EXPECT_EQ(bagReply["id"], 1);
  EXPECT_EQ(bagReply["bag"]["id"], session.held()->id);
  EXPECT_FALSE(bagReply.contains("lease")) << "the lease's token stays in the session";
  showHeldBag(session, 3);

  // View commands are queued and three steps have started, all delivered: the decision waits for step 4.
  ScreeningSession::Admission deferred =
      session.admit(decideCommand(2, screening::Verdict::kClear), session::ViewProgress{true, 3, 3});
  ASSERT_EQ(deferred.kind, Kind::kDeferred);
  EXPECT_TRUE(deferred.stepWanted);
  // Anything else meanwhile is refused: one bag command at a time.
  const ScreeningSession::Admission second = session.admit(nextCommand(3), session::ViewProgress{});
  ASSERT_EQ(second.kind, Kind::kRefused);
  EXPECT_EQ(json::parse(second.errorText)["error"]["code"], "busy");
  EXPECT_FALSE(session.stepDelivered(3, false)) << "step 3 did not hold the queued commands";
  auto admitted = session.stepDelivered(4, false);
  ASSERT_TRUE(admitted);
  ASSERT_EQ(admitted->kind, Kind::kRun);
  EXPECT_EQ(admitted->bagId, session.held()->id);
  EXPECT_EQ(std::get<protocol::DecisionRequest>(admitted->command.body).leaseToken, session.held()->leaseToken);

  const std::int64_t bagId = session.held()->id;
  const ScreeningSession::Outcome decided = session.execute(*admitted);
  session.complete(decided);
  ASSERT_FALSE(decided.error) << decided.replyText;
  EXPECT_TRUE(decided.released);
  EXPECT_FALSE(session.held());
  const json decidedReply = json::parse(decided.replyText);
  EXPECT_EQ(decidedReply["type"], "decided");
  EXPECT_EQ(decidedReply["id"], 2);
  EXPECT_EQ(decidedReply["decision"]["verdict"], "clear");
  EXPECT_EQ(service().store().getBag(bagId)->status, screening::BagStatus::kDecided);
}

TEST_F(ScreeningSessionTest, ADeferredDecisionRunsAfterTheBoundEvenWhileViewCommandsKeepComing) {
  upload(1);
  ScreeningSession session(&service(), kAlice);
  ASSERT_FALSE(runNow(session, nextCommand(1)).error);
  showHeldBag(session, 1);
  ASSERT_EQ(session.admit(decideCommand(2, screening::Verdict::kClear), session::ViewProgress{false, 5, 4}).kind,
            Kind::kDeferred);
  // The step under way (5) holds the commands taken before it; after it, input keeps being queued.
  for (int n = 1; n < ScreeningSession::kMaxStepsDeferred; ++n) {
    EXPECT_FALSE(session.stepDelivered(4 + n, true)) << "released after " << n << " steps";
  }
  const auto admitted = session.stepDelivered(4 + ScreeningSession::kMaxStepsDeferred, true);
  ASSERT_TRUE(admitted);
  EXPECT_EQ(admitted->kind, Kind::kRun);
}

TEST_F(ScreeningSessionTest, ADecisionWithoutAHeldBagOrAStoreIsRefusedAndAFullPoolFreesTheSession) {
  upload(1);
  ScreeningSession session(&service(), kAlice);
  const ScreeningSession::Admission noBag =
      session.admit(decideCommand(1, screening::Verdict::kClear), session::ViewProgress{});
  ASSERT_EQ(noBag.kind, Kind::kRefused);
  EXPECT_EQ(json::parse(noBag.errorText)["error"]["code"], "lease_lost");

  ScreeningSession withoutStore(nullptr, kAlice);
  const ScreeningSession::Admission noStore = withoutStore.admit(nextCommand(2), session::ViewProgress{});
  ASSERT_EQ(noStore.kind, Kind::kRefused);
  EXPECT_EQ(json::parse(noStore.errorText)["error"]["code"], "store_unavailable");

  // An admitted command the transport cannot start leaves the session free for the next one.
  const ScreeningSession::Admission admitted = session.admit(nextCommand(3), session::ViewProgress{});
  ASSERT_EQ(admitted.kind, Kind::kRun);
  EXPECT_TRUE(session.commandRunning());
  EXPECT_EQ(json::parse(session.refuseAdmitted(admitted, "busy", "full"))["id"], 3);
  EXPECT_FALSE(session.commandRunning());
  EXPECT_EQ(session.admit(nextCommand(4), session::ViewProgress{}).kind, Kind::kRun);
}

TEST_F(ScreeningSessionTest, RenewalKeepsTheBagUntilTheStoreTakesItBack) {
  upload(1);
  ScreeningSession session(&service(), kAlice);
  ASSERT_FALSE(runNow(session, nextCommand(1)).error);
  const session::HeldBag held = *session.held();
  EXPECT_EQ(session.renewalInterval(), std::chrono::milliseconds(service().settings().leaseMs / 3));

  const ScreeningSession::Renewal kept = session.renew(held);
  EXPECT_FALSE(kept.lostText);
  EXPECT_FALSE(kept.failure);
  EXPECT_EQ(session.completeRenewal(held, kept), ScreeningSession::AfterRenewal::kRenewAgain);
  ASSERT_TRUE(session.held());

  // The store gives the bag back to the queue (as a supervisor's release does): the next renewal loses it.
  service().store().release(held.id, session::storeActor(kAlice), held.leaseToken,
                           nowMs());
  const ScreeningSession::Renewal lost = session.renew(held);
  ASSERT_TRUE(lost.lostText);
  EXPECT_EQ(json::parse(*lost.lostText)["type"], "error");
  EXPECT_EQ(session.completeRenewal(held, lost), ScreeningSession::AfterRenewal::kLost);
  EXPECT_FALSE(session.held());
  // An answer about a bag no longer held changes nothing.
  EXPECT_EQ(session.completeRenewal(held, kept), ScreeningSession::AfterRenewal::kNothing);
}

TEST_F(ScreeningSessionTest, AHeldBagStaysOnScreenAndIsDecidedOnlyOnceShownWithWhatWasSeenInTheTrail) {
  upload(1);
  ScreeningSession session(&service(), kAlice);
  ASSERT_FALSE(runNow(session, nextCommand(1)).error);
  const std::int64_t bagId = session.held()->id;
  const std::string bagVolume = session::ScreeningService::volumeIdFor(bagId);

  // Another volume may not be opened while the bag is held; the bag's own may, and other commands pass.
  protocol::SessionCommand openDemo{7, protocol::OpenCommand{}};
  std::get<protocol::OpenCommand>(openDemo.body).volume = "demo";
  const auto refused = session.refuseView(openDemo);
  ASSERT_TRUE(refused);
  EXPECT_EQ(json::parse(*refused)["error"]["code"], "bag_held");
  EXPECT_EQ(json::parse(*refused)["id"], 7);
  protocol::SessionCommand openBag{8, protocol::OpenCommand{}};
  std::get<protocol::OpenCommand>(openBag.body).volume = bagVolume;
  EXPECT_FALSE(session.refuseView(openBag));
  EXPECT_FALSE(session.refuseView(protocol::SessionCommand{9, protocol::LensCloseCommand{}}));

  // Frames of another volume are not frames of the bag: the decision is refused until the bag is shown.
  session.frameDelivered("demo", false, nowMs());
  const ScreeningSession::Admission unseen =
      session.admit(decideCommand(10, screening::Verdict::kClear), session::ViewProgress{});
  ASSERT_EQ(unseen.kind, Kind::kRefused);
  EXPECT_EQ(json::parse(unseen.errorText)["error"]["code"], "not_seen");
  EXPECT_EQ(service().store().getBag(bagId)->status, screening::BagStatus::kAssigned);

  showHeldBag(session, 5, 2);
  const ScreeningSession::Outcome decided = runNow(session, decideCommand(11, screening::Verdict::kClear));
  ASSERT_FALSE(decided.error) << decided.replyText;
  service().flushAudit();
  screening::AuditFilter filter;
  filter.bagId = bagId;
  filter.limit = screening::kMaxPageLimit;
  std::optional<json> viewing;
  for (const auto& record : service().store().listAudit(filter)) {
    if (record.action == "bag.decided") viewing = json::parse(record.payload)["viewing"];
  }
  ASSERT_TRUE(viewing) << "no bag.decided record";
  EXPECT_EQ((*viewing)["frames"], 5);
  EXPECT_EQ((*viewing)["lensFrames"], 2);
  EXPECT_EQ((*viewing)["lensUsed"], true);
  EXPECT_GE((*viewing)["viewedMs"].get<std::int64_t>(), 0);
  // Released: other volumes may be opened again.
  EXPECT_FALSE(session.refuseView(openDemo));
}

TEST_F(ScreeningSessionTest, ARestDecisionNeedsTheCallersOwnRenderOfTheBag) {
  upload(1);
  const session::Identity bob{"bob", session::Role::kScreener};
  const protocol::NextBagReply claim = service().nextBag(kAlice, protocol::NextBagRequest{});
  ASSERT_TRUE(claim.bag);
  const std::int64_t bagId = claim.bag->id;
  protocol::DecisionRequest clear;
  clear.verdict = screening::Verdict::kClear;
  clear.leaseToken = claim.lease.token;
  const auto decide = [&] {
    return session::decideBag(service(), kAlice, bagId, clear,
                              service().shownOverRest().shownTo(bagId, kAlice.user, nowMs()));
  };
  try {
    decide();
    FAIL() << "decided a bag nobody rendered";
  } catch (const session::ApiError& e) {
    EXPECT_EQ(e.status(), 409);
    EXPECT_EQ(e.error().code(), "not_seen");
  }
  // Someone else's render does not count for alice.
  service().shownOverRest().frame(bagId, bob.user, false, nowMs());
  EXPECT_THROW(decide(), session::ApiError);
  service().shownOverRest().frame(bagId, kAlice.user, true, nowMs());
  const protocol::DecisionReply reply = decide();
  ASSERT_TRUE(reply.decision);
  EXPECT_FALSE(service().shownOverRest().shownTo(bagId, bob.user, nowMs())) << "a decided bag's tallies stay";
}

}  // namespace
}  // namespace unveil::server
