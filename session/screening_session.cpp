// A session's hold on a screening bag: admission and ordering of bag commands, the store's work, lease renewal.
#include "session/screening_session.h"

#include <algorithm>
#include <utility>
#include <variant>

#include "protocol/errors.h"
#include "protocol/session_messages.h"
#include "session/api_services.h"
#include "session/screening_service.h"

namespace unveil::session {
namespace {

namespace ec = protocol::error_code;

std::string dumpReply(const nlohmann::json& reply) {
  return reply.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace

protocol::DecisionReply decideBag(ScreeningService& service, const Identity& caller, std::int64_t bagId,
                                  const protocol::DecisionRequest& request) {
  return service.decide(bagId, caller, request);
}

ScreeningSession::ScreeningSession(ScreeningService* service, Identity identity)
    : service_(service), identity_(std::move(identity)) {}

std::string ScreeningSession::errorText(std::string_view code, const std::string& message,
                                        std::uint64_t commandId) const {
  return dumpReply(protocol::errorMessageJson(protocol::ProtocolError(code, message), commandId));
}

ScreeningSession::Admission ScreeningSession::admit(protocol::BagCommand command, const ViewProgress& view) {
  if (service_ == nullptr) {
    return Admission{Admission::Kind::kRefused, {}, 0,
                     errorText("store_unavailable", "this server runs without a screening store", command.id)};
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
    return Admission{Admission::Kind::kRefused, {}, 0,
                     errorText(ec::kBusy, "the previous bag command is still running", command.id)};
  }
  if (auto* decision = std::get_if<protocol::DecisionRequest>(&command.body)) {
    if (!held_) {
      return Admission{Admission::Kind::kRefused, {}, 0,
                       errorText("lease_lost", "this session holds no bag; take one with bag.next", command.id)};
    }
    decision->leaseToken = held_->leaseToken;
  }
  running_ = true;
  Admission admitted;
  admitted.kind = Admission::Kind::kRun;
  admitted.bagId = held_ ? held_->id : 0;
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
    } else {
      const protocol::DecisionReply reply =
          decideBag(*service_, identity_, admitted.bagId, std::get<protocol::DecisionRequest>(command.body));
      // A projected threat, scored: the bag stays this session's, to be screened again without it.
      outcome.released = !reply.tip.has_value();
      outcome.replyText = dumpReply(protocol::toSessionJson(reply, command.id));
    }
  } catch (const ApiError& e) {
    outcome.error = true;
    outcome.replyText = dumpReply(protocol::errorMessageJson(e.error(), command.id));
  } catch (const std::exception& e) {
    outcome.error = true;
    outcome.replyText = errorText(ec::kInternal, e.what(), command.id);
  }
  return outcome;
}

void ScreeningSession::complete(const Outcome& outcome) {
  running_ = false;
  if (outcome.taken) held_ = outcome.taken;
  if (outcome.released) held_.reset();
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
    return AfterRenewal::kLost;
  }
  return AfterRenewal::kRenewAgain;
}

}  // namespace unveil::session
