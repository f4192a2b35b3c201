// A session's hold on a screening bag: admission and ordering of bag commands, the store's work, lease renewal.
#include "session/screening_session.h"

#include <algorithm>
#include <utility>
#include <variant>

#include "protocol/errors.h"
#include "protocol/session_messages.h"
#include "session/api_services.h"
#include "session/bag_candidates.h"
#include "session/screening_service.h"
#include "session/screening_terms.h"

namespace unveil::session {
namespace {

namespace ec = protocol::error_code;

ScreeningSession::Admission refusal(std::string errorText) {
  ScreeningSession::Admission refused;
  refused.kind = ScreeningSession::Admission::Kind::kRefused;
  refused.errorText = std::move(errorText);
  return refused;
}

std::string dumpReply(const nlohmann::json& reply) {
  return reply.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace

protocol::DecisionReply decideBag(ScreeningService& service, const Identity& caller, std::int64_t bagId,
                                  const protocol::DecisionRequest& request,
                                  const std::optional<screening::Viewing>& viewing) {
  if (!viewing || viewing->frames == 0) {
    // Only the bag's holder hears it: anyone else gets the store's own refusal (lease lost, already decided).
    const std::optional<screening::Bag> bag = service.store().getBag(bagId);
    const bool holder = bag && bag->status == screening::BagStatus::kAssigned && bag->holder &&
                        bag->holder->user == caller.user;
    if (!holder) return service.decide(bagId, caller, request, viewing);
    throw ApiError(409, "not_seen",
                   "bag " + std::to_string(bagId) + " was not shown to you; open its volume (" +
                       ScreeningService::volumeIdFor(bagId) + ") and look before deciding");
  }
  protocol::DecisionReply reply = service.decide(bagId, caller, request, viewing);
  if (!reply.tip) {
    service.shownOverRest().forget(bagId);
  } else {
    service.shownOverRest().stop(bagId, caller.user, screeningNowMs());
  }
  return reply;
}

protocol::AlarmAnswerReply answerBagAlarm(ScreeningService& service, const Identity& caller, std::int64_t bagId,
                                          const protocol::AlarmAnswerRequest& request,
                                          const std::optional<screening::Viewing>& viewing) {
  if (!viewing || viewing->frames == 0) {
    const std::optional<screening::Bag> bag = service.store().getBag(bagId);
    const bool holder = bag && bag->status == screening::BagStatus::kAssigned && bag->holder &&
                        bag->holder->user == caller.user;
    if (!holder) return service.answerAlarm(bagId, caller, request, viewing);
    throw ApiError(409, "not_seen",
                   "bag " + std::to_string(bagId) + " was not shown to you; open its volume (" +
                       ScreeningService::volumeIdFor(bagId) + ") and look before answering its alarms");
  }
  return service.answerAlarm(bagId, caller, request, viewing);
}

ScreeningSession::ScreeningSession(ScreeningService* service, Identity identity)
    : service_(service), identity_(std::move(identity)) {}

std::string ScreeningSession::errorText(std::string_view code, const std::string& message,
                                        std::uint64_t commandId) const {
  return dumpReply(protocol::errorMessageJson(protocol::ProtocolError(code, message), commandId));
}

ScreeningSession::Admission ScreeningSession::admit(protocol::BagCommand command, const ViewProgress& view) {
  if (service_ == nullptr) {
    return refusal(errorText("store_unavailable", "this server runs without a screening store", command.id));
  }
  const bool viewPending = view.inputQueued || view.stepsStarted > view.stepsDelivered;
  if (viewPending && !deferred_ && !running_) {
    // Queued commands go into the next step; commands already taken are in the step under way.
    deferredUntilStep_ = view.inputQueued ? view.stepsStarted + 1 : view.stepsStarted;
    stepsSinceDeferred_ = 0;
    deferred_ = std::move(command);
    Admission deferred;
    deferred.kind = Admission::Kind::kDeferred;
    deferred.stepWanted = view.inputQueued;
    return deferred;
  }
  return run(std::move(command));
}

ScreeningSession::Admission ScreeningSession::run(protocol::BagCommand command) {
  if (running_ || deferred_) {
    return refusal(errorText(ec::kBusy, "the previous bag command is still running", command.id));
  }
  auto* decision = std::get_if<protocol::DecisionRequest>(&command.body);
  auto* answer = std::get_if<protocol::AlarmAnswerRequest>(&command.body);
  if (std::holds_alternative<protocol::CandidateOutcomeRequest>(command.body) && !held_) {
    return refusal(errorText("lease_lost", "this session holds no bag; take one with bag.next", command.id));
  }
  if (decision != nullptr || answer != nullptr) {
    if (!held_) {
      return refusal(errorText("lease_lost", "this session holds no bag; take one with bag.next", command.id));
    }
    if (!viewing_.seen()) {
      return refusal(errorText("not_seen",
                                 "bag " + std::to_string(held_->id) + " was not shown in this session; open its volume (" +
                                     ScreeningService::volumeIdFor(held_->id) + ") and look before " +
                                     (decision != nullptr ? "deciding" : "answering its alarms"),
                                 command.id));
    }
    (decision != nullptr ? decision->leaseToken : answer->leaseToken) = held_->leaseToken;
  }
  running_ = true;
  Admission admitted;
  admitted.kind = Admission::Kind::kRun;
  admitted.bagId = held_ ? held_->id : 0;
  if (decision != nullptr || answer != nullptr) admitted.viewing = viewing_.at(screeningNowMs());
  admitted.command = std::move(command);
  return admitted;
}

std::optional<ScreeningSession::Admission> ScreeningSession::stepDelivered(std::uint64_t step, bool inputQueued) {
  if (!deferred_ || step < deferredUntilStep_) return std::nullopt;
  if (inputQueued && ++stepsSinceDeferred_ < kMaxStepsDeferred) return std::nullopt;
  protocol::BagCommand command = std::move(*deferred_);
  deferred_.reset();
  return run(std::move(command));
}

std::string ScreeningSession::refuseAdmitted(const Admission& admitted, std::string_view code,
                                             const std::string& message) {
  running_ = false;
  return errorText(code, message, admitted.command.id);
}

ScreeningSession::Outcome ScreeningSession::execute(const Admission& admitted) const {
  const protocol::BagCommand& command = admitted.command;
  Outcome outcome;
  try {
    if (const auto* next = std::get_if<protocol::NextBagRequest>(&command.body)) {
      const protocol::NextBagReply reply = service_->nextBag(identity_, *next);
      if (reply.bag) outcome.taken = HeldBag{reply.bag->id, reply.lease.token};
      outcome.replyText = dumpReply(protocol::toSessionJson(reply, command.id));
    } else if (const auto* answer = std::get_if<protocol::AlarmAnswerRequest>(&command.body)) {
      const protocol::AlarmAnswerReply reply = answerBagAlarm(*service_, identity_, admitted.bagId, *answer, admitted.viewing);
      outcome.replyText = dumpReply(protocol::toSessionJson(reply, command.id));
    } else if (const auto* candidate = std::get_if<protocol::CandidateOutcomeRequest>(&command.body)) {
      outcome.replyText = dumpReply(protocol::toSessionJson(recordCandidateOutcome(admitted.bagId, *candidate), command.id));
    } else {
      const protocol::DecisionReply reply = decideBag(*service_, identity_, admitted.bagId,
                                                      std::get<protocol::DecisionRequest>(command.body), admitted.viewing);
      // A projected threat, scored: the bag stays this session's, to be screened again without it.
      outcome.released = !reply.tip.has_value();
      outcome.tipScored = reply.tip.has_value();
      outcome.replyText = dumpReply(protocol::toSessionJson(reply, command.id));
    }
  } catch (const ApiError& e) {
    outcome.error = true;
    outcome.replyText = dumpReply(protocol::errorMessageJson(e.error(), command.id));
  } catch (const protocol::ProtocolError& e) {
    outcome.error = true;
    outcome.replyText = dumpReply(protocol::errorMessageJson(e, command.id));
  } catch (const std::exception& e) {
    outcome.error = true;
    outcome.replyText = errorText(ec::kInternal, e.what(), command.id);
  }
  return outcome;
}

protocol::CandidateOutcomeReply ScreeningSession::recordCandidateOutcome(
    std::int64_t bagId, const protocol::CandidateOutcomeRequest& request) const {
  namespace ec = protocol::error_code;
  using Status = CandidateAnswer::Status;
  const std::string volumeId = ScreeningService::volumeIdFor(bagId);
  if (candidates_ == nullptr) {
    throw protocol::ProtocolError(ec::kCandidatesUnavailable, "this server searches no candidates");
  }
  // On a pool thread: the wait for a search still under way blocks no session.
  const CandidateAnswer found = candidates_->wait(volumeId, candidates_->settings().waitBound());
  switch (found.status) {
    case Status::kReady:
      break;
    case Status::kPending:
      throw protocol::ProtocolError(ec::kCandidatesPending, "the candidate search of bag " + std::to_string(bagId) +
                                                                " has not finished; send the outcome again shortly");
    case Status::kNoCalibration:
      throw protocol::ProtocolError(ec::kNoCalibration, found.whyNot);
    case Status::kFailed:
      throw protocol::ProtocolError(ec::kInternal, found.whyNot);
    case Status::kUnknownVolume:
      throw protocol::ProtocolError(ec::kCandidatesUnavailable, "bag " + std::to_string(bagId) +
                                                                    " is not loaded, so it has no candidates now");
  }
  const std::size_t count = std::min<std::size_t>(found.search->candidates.size(), protocol::kMaxCandidateIndex);
  if (static_cast<std::size_t>(request.index) > count) {
    throw protocol::ProtocolError(ec::kInvalidField,
                                  "bag " + std::to_string(bagId) + " has " + std::to_string(count) +
                                      " candidate(s): index must lie in [1, " + std::to_string(count) + "]",
                                  "index");
  }
  Candidate candidate = found.search->candidates[static_cast<std::size_t>(request.index) - 1];
  candidate.id = request.index;  // the rank the tour showed it under
  const bool marked = request.outcome == protocol::CandidateOutcome::kMarked;
  const protocol::ScreeningMark mark = candidateMark(candidate);
  nlohmann::json payload{{"index", request.index},
                         {"class", candidateClassName(candidate.materialClass)},
                         {"score", candidate.score},
                         {"anchorMm", nlohmann::json::array({mark.pointMm[0], mark.pointMm[1], mark.pointMm[2]})}};
  // In order after the session's own records of the bag (its commands, the candidate shown), and written before
  // the reply: a decision with the mark comes after it in the trail.
  service_->recordLater(identity_, bagId, marked ? "candidate.marked" : "candidate.skipped", std::move(payload));
  service_->flushAudit();
  protocol::CandidateOutcomeReply reply;
  reply.bag = bagId;
  reply.index = request.index;
  reply.outcome = request.outcome;
  if (marked) reply.mark = mark;
  return reply;
}

void ScreeningSession::complete(const Outcome& outcome) {
  running_ = false;
  if (outcome.taken) {
    // The same bag again (resumed) keeps what was shown of it.
    if (!held_ || held_->id != outcome.taken->id) viewing_ = ViewingTally{};
    held_ = outcome.taken;
  }
  if (outcome.released) {
    held_.reset();
    viewing_ = ViewingTally{};
  }
  // What the screener saw of the bag ends at the scored decision: the reveal's frames (the lens opened on the
  // threat) and the look without the threat after it are not counted.
  if (outcome.tipScored) viewing_.stop(screeningNowMs());
}

std::optional<std::string> ScreeningSession::refuseView(const protocol::SessionCommand& command) const {
  const auto* open = std::get_if<protocol::OpenCommand>(&command.body);
  if (open == nullptr || !held_) return std::nullopt;
  const std::string bagVolume = ScreeningService::volumeIdFor(held_->id);
  if (open->volume == bagVolume) return std::nullopt;
  return errorText("bag_held",
                   "you hold bag " + std::to_string(held_->id) + "; decide it before opening another volume (" +
                       bagVolume + " stays on screen)",
                   command.id);
}

void ScreeningSession::record(std::vector<SessionAuditNote> notes) const {
  if (service_ == nullptr) return;
  for (auto& note : notes) service_->recordLater(identity_, note.bag, std::move(note.action), std::move(note.payload));
}

void ScreeningSession::frameDelivered(std::string_view volumeId, bool lensOpen, std::int64_t nowMs) {
  if (held_ && volumeId == ScreeningService::volumeIdFor(held_->id)) viewing_.frame(lensOpen, nowMs);
}

std::chrono::milliseconds ScreeningSession::renewalInterval() const {
  const std::int64_t leaseMs = service_ != nullptr ? service_->settings().leaseMs : 0;
  return std::chrono::milliseconds(std::max<std::int64_t>(leaseMs / 3, 100));
}

ScreeningSession::Renewal ScreeningSession::renew(const HeldBag& held) const {
  Renewal renewal;
  try {
    service_->renewLease(held.id, identity_, held.leaseToken);
  } catch (const ApiError& error) {
    renewal.lostText = dumpReply(protocol::errorMessageJson(error.error(), std::nullopt));
  } catch (const std::exception& error) {
    renewal.failure = error.what();
  }
  return renewal;
}

ScreeningSession::AfterRenewal ScreeningSession::completeRenewal(const HeldBag& renewed, const Renewal& renewal) {
  if (!held_ || *held_ != renewed) return AfterRenewal::kNothing;
  // A bag command that ran meanwhile (a decision) says what is held; this answer may predate it.
  if (running_) return AfterRenewal::kRenewAgain;
  if (renewal.lostText) {
    held_.reset();
    viewing_ = ViewingTally{};
    return AfterRenewal::kLost;
  }
  return AfterRenewal::kRenewAgain;
}

}  // namespace unveil::session
