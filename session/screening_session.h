// A session's hold on a screening bag, without sockets: the bag it took and its lease, the lease kept alive while
// the bag is held, and a bag command's place after the view commands sent before it.
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "protocol/screening_messages.h"
#include "protocol/session_messages.h"
#include "screening/types.h"
#include "session/bag_viewing.h"
#include "session/session_runner.h"
#include "session/access.h"

namespace unveil::session {

class ScreeningService;
class CandidateCache;

// The bag a session holds and the lease that proves it.
struct HeldBag {
  std::int64_t id = 0;
  std::string leaseToken;
  bool operator==(const HeldBag&) const = default;
};

// Where a session's view commands stand when a bag command comes, as its transport counts its steps.
struct ViewProgress {
  bool inputQueued = false;          // view commands wait for the next step
  std::uint64_t stepsStarted = 0;    // steps a render worker has begun
  std::uint64_t stepsDelivered = 0;  // the newest step whose replies and frame reached the transport
};

// The one path of a decision by lease, for a session's bag.decide and for POST /api/v1/bags/{id}/decision: a bag
// is decided only by someone it was shown to (`viewing` null or without frames: 409 not_seen), and the decision's
// audit record says what they saw.
protocol::DecisionReply decideBag(ScreeningService& service, const Identity& caller, std::int64_t bagId,
                                  const protocol::DecisionRequest& request,
                                  const std::optional<screening::Viewing>& viewing);

// The one path of an answer to a scanner's alarm, for a session's bag.alarm and POST /api/v1/bags/{id}/alarms: as a
// decision, it is given only by someone the bag was shown to (409 not_seen), and its record says what they saw.
protocol::AlarmAnswerReply answerBagAlarm(ScreeningService& service, const Identity& caller, std::int64_t bagId,
                                          const protocol::AlarmAnswerRequest& request,
                                          const std::optional<screening::Viewing>& viewing);

// Used by one transport thread at a time (a WebSocket session's strand), except execute() and renew(), which read
// nothing that the other calls change and run on a pool thread while the store works.
class ScreeningSession {
 public:
  // A bag command deferred behind view commands runs after at most this many delivered steps, even while view
  // commands keep coming.
  static constexpr int kMaxStepsDeferred = 8;

  // `service` null: the server runs without a store, and every bag command is refused (store_unavailable).
  ScreeningSession(ScreeningService* service, Identity identity);
  // bag.candidate finds the held bag's candidates here (null: it answers candidates_unavailable). Call before the
  // first command; the cache outlives the session.
  void useCandidates(CandidateCache* candidates) { candidates_ = candidates; }

  // What becomes of a bag command that came now.
  struct Admission {
    enum class Kind {
      kRun,       // execute() it now, on a pool thread
      kDeferred,  // it waits for the steps that hold the view commands sent before it (stepDelivered)
      kRefused,   // errorText is the reply
    };
    Kind kind = Kind::kRefused;
    protocol::BagCommand command;   // kRun: a decision or an alarm's answer carries the held lease's token
    std::int64_t bagId = 0;         // kRun: the bag held when it was admitted
    std::optional<screening::Viewing> viewing;  // kRun, a decision or answer: what this session showed of the bag
    std::string errorText;          // kRefused
    bool stepWanted = false;        // kDeferred: view commands are queued; a step must run for them
  };
  // One bag command at a time: a second one while the first is deferred or running is refused (busy), so that a
  // decision never overtakes the claim it belongs to. A decision or an alarm's answer needs a held bag (lease_lost)
  // that this session has shown (not_seen); a candidate's outcome needs a held bag.
  Admission admit(protocol::BagCommand command, const ViewProgress& view);
  // The step `step` was delivered: the deferred command, admitted, once the steps holding the view commands sent
  // before it are delivered and nothing is queued any more (or kMaxStepsDeferred steps later).
  std::optional<Admission> stepDelivered(std::uint64_t step, bool inputQueued);
  // The transport could not start an admitted command (its pool is full): the error reply; nothing runs.
  std::string refuseAdmitted(const Admission& admitted, std::string_view code, const std::string& message);

  // What the store answered.
  struct Outcome {
    std::string replyText;
    bool error = false;
    std::optional<HeldBag> taken;  // bag.next gave a bag
    bool released = false;         // the bag was decided and is no longer held
    bool tipScored = false;        // a decision scored on a projected threat: the time on the bag stops
  };
  // The store's work of an admitted command (blocks; on a pool thread).
  Outcome execute(const Admission& admitted) const;
  // Back on the transport: the outcome says what is held now.
  void complete(const Outcome& outcome);

  const std::optional<HeldBag>& held() const { return held_; }
  // While a bag is held the session shows that bag: a view command that opens another volume gets this error
  // reply (bag_held) instead of being applied; nullopt for every other command.
  std::optional<std::string> refuseView(const protocol::SessionCommand& command) const;
  // The records a step of the session produced on a bag (its commands and the view after them, still frames),
  // handed to the audit writer in order; they are written even when the client has gone.
  void record(std::vector<SessionAuditNote> notes) const;
  // A frame the session delivered, of `volumeId`, with the lens open or not: counted when it shows the held bag.
  void frameDelivered(std::string_view volumeId, bool lensOpen, std::int64_t nowMs);
  bool commandRunning() const { return running_; }
  // While a bag is held its lease is renewed this often (a third of the lease time): an open session is a screener
  // at work, however long they look without a command.
  std::chrono::milliseconds renewalInterval() const;

  // A renewal's answer: the lease is lost (taken back by the store: expired while it was away, released by a
  // supervisor), with the error reply for the client; or it failed for another reason, kept for the log.
  struct Renewal {
    std::optional<std::string> lostText;
    std::optional<std::string> failure;
  };
  // Renews `held`'s lease (blocks; on a pool thread).
  Renewal renew(const HeldBag& held) const;
  enum class AfterRenewal {
    kRenewAgain,  // renew again after renewalInterval()
    kLost,        // the bag is no longer held: send lostText
    kNothing,     // what is held changed meanwhile; the command that changed it decides what follows
  };
  AfterRenewal completeRenewal(const HeldBag& renewed, const Renewal& renewal);

 private:
  Admission run(protocol::BagCommand command);
  std::string errorText(std::string_view code, const std::string& message, std::uint64_t commandId) const;

  // bag.candidate: the outcome recorded (candidate.marked, candidate.skipped) and, when marked, the mark.
  protocol::CandidateOutcomeReply recordCandidateOutcome(std::int64_t bagId,
                                                         const protocol::CandidateOutcomeRequest& request) const;

  ScreeningService* service_;
  CandidateCache* candidates_ = nullptr;
  const Identity identity_;
  std::optional<HeldBag> held_;
  ViewingTally viewing_;  // of the held bag
  bool running_ = false;
  std::optional<protocol::BagCommand> deferred_;
  std::uint64_t deferredUntilStep_ = 0;
  int stepsSinceDeferred_ = 0;
};

}  // namespace unveil::session
