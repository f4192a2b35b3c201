// The screening service's own work: its parts made and wired, the watcher thread (inbox listings, lease sweeps,
// prefetch rounds), who may see a bag's volume, and the claims, decisions and renewals that take the store, the
// residency and the audit writer together, answered as the typed messages of protocol/screening_messages.h.
#include "session/screening_service.h"

#include <algorithm>
#include <chrono>
#include <memory>

#include <spdlog/spdlog.h>

#include "protocol/errors.h"
#include "protocol/session_messages.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"
#include "render/tip/projection.h"
#include "render/tip/threat_model.h"
#include "screening/store_factory.h"
#include "session/api_services.h"
#include "session/bag_candidates.h"
#include "session/screening_conversion.h"
#include "session/services.h"
#include "session/tip_score.h"

namespace unveil::session {

namespace fs = std::filesystem;
namespace ec = protocol::error_code;
using nlohmann::json;
using screening::BagId;
using screening::StoreError;
using screening::StoreErrorCode;
using screening::TimeMs;

std::string ScreeningService::volumeIdFor(BagId id) { return volumeIdOfBag(id); }

namespace {

ScreeningSettings checked(ScreeningSettings settings) {
  if (!(settings.tipRate >= 0 && settings.tipRate <= 1)) {
    throw StoreError(StoreErrorCode::kInvalidInput, "the TIP rate must lie in [0, 1]");
  }
  return settings;
}

}  // namespace

ScreeningService::ScreeningService(ScreeningSettings settings, Services& services)
    : settings_(checked(std::move(settings))),
      services_(services),
      store_(screening::openStore(settings_.storeSpec, settings_.storeOptions)),
      scannerReports_(settings_, *store_),
      intake_(settings_, *store_, services_, scannerReports_, [this] { wantPrefetch(); }),
      residency_(settings_, *store_, services_, intake_.inboxRoot()),
      audit_(*store_, settings_.allowBrokenAudit),
      reports_(*store_),
      replay_(*store_, services_, residency_) {
  const fs::path& inboxRoot = intake_.inboxRoot();
  spdlog::info("screening store: {} (schema {}), lease {} s, at most {} bag(s) resident{}", store_->describe(),
               store_->schemaVersion(), settings_.leaseMs / 1000, settings_.maxResidentBags,
               inboxRoot.empty() ? std::string() : ", inbox " + inboxRoot.string());
  audit_.verifyAtStart();
  if (!readOnly()) scannerReports_.indexStore();
  services_.setVolumeGate([this](const Identity& caller, const std::string& volumeId) { return maySee(caller, volumeId); });
}

ScreeningService::~ScreeningService() {
  services_.setVolumeGate({});
  stop();
}

bool ScreeningService::maySee(const Identity& caller, std::string_view volumeId) const {
  const std::optional<BagId> bag = bagIdOfVolume(volumeId);
  if (!bag) return true;
  switch (storeRole(caller.role)) {
    case screening::Role::kSupervisor:
      return true;
    case screening::Role::kScreener:
      break;
    default:
      return false;  // automation adds bags and never looks into them
  }
  try {
    const std::optional<screening::Bag> stored = store_->getBag(*bag);
    return stored && stored->holder && stored->holder->user == caller.user;
  } catch (const StoreError& e) {
    spdlog::warn("screening store: cannot tell who holds bag {}: {}", *bag, e.what());
    return false;
  }
}

void ScreeningService::start() {
  std::lock_guard lock(runMutex_);
  if (thread_.joinable() || audit_.running()) return;
  stopping_ = false;
  // A read-only store takes no scans and returns no leases: nothing would be written.
  if (!readOnly()) thread_ = std::thread([this] { run(); });
  audit_.start();
}

void ScreeningService::stop() {
  {
    std::lock_guard lock(runMutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  audit_.stop();
}

void ScreeningService::stopIntake() {
  intake_.stop();
  {
    std::lock_guard lock(runMutex_);
    stopping_ = true;
  }
  wake_.notify_all();
}

void ScreeningService::run() {
  auto nextSweep = std::chrono::steady_clock::now();
  const bool inbox = !intake_.inboxRoot().empty();
  const auto interval = inbox ? std::min(settings_.inboxPoll, settings_.sweepInterval) : settings_.sweepInterval;
  std::unique_lock lock(runMutex_);
  while (!stopping_) {
    lock.unlock();
    // A store that cannot be reached for a moment costs a listing, never the thread.
    try {
      if (inbox) scanInbox();
      if (std::chrono::steady_clock::now() >= nextSweep) {
        const int returned = store_->sweepExpiredLeases(screeningNowMs());
        if (returned > 0) spdlog::info("screening: {} expired lease(s) returned to the queue", returned);
        scannerReports_.expire(screeningNowMs());
        nextSweep = std::chrono::steady_clock::now() + settings_.sweepInterval;
      }
      residency_.prefetch([this] {
        std::lock_guard guard(runMutex_);
        return stopping_;
      });
    } catch (const std::exception& e) {
      spdlog::warn("screening: {}", e.what());
    }
    lock.lock();
    wake_.wait_for(lock, interval, [this] { return stopping_ || prefetchWanted_; });
    prefetchWanted_ = false;
  }
}

void ScreeningService::wantPrefetch() {
  if (settings_.prefetchBags <= 0) return;
  {
    std::lock_guard lock(runMutex_);
    prefetchWanted_ = true;
  }
  wake_.notify_one();
}

protocol::NextBagReply ScreeningService::nextBag(const Identity& caller, const protocol::NextBagRequest& request) {
  audit_.requireWritable();
  const screening::Actor actor = storeActor(caller);
  try {
    for (int attempt = 0; attempt < ScreeningSettings::kMaxLoadAttemptsPerClaim; ++attempt) {
      // A named bag (PROTOCOL.md 6.3) is that bag or a refusal, never another one.
      const auto claim = request.bagId
                             ? std::optional(store_->claimBag(*request.bagId, actor, request.level, settings_.leaseMs,
                                                              screeningNowMs()))
                             : store_->claimNext(actor, request.level, settings_.leaseMs, screeningNowMs());
      if (!claim) {
        protocol::NextBagReply none;
        none.queues = toMessage(store_->queueCounts());
        return none;
      }
      try {
        // The session's records of the bag it takes back (the reveal's still frames) precede the tip.removed
        // that settling its threat may write.
        if (claim->resumed) flushAudit();
        const BagResidency::TipChoice tip = residency_.settleTip(*claim, actor);
        residency_.makeResident(claim->bag, tip.project ? &actor : nullptr, tip.replace);
      } catch (const ApiError&) {
        // No room: the bag goes back to its place in the queue for someone else.
        store_->release(claim->bag.id, actor, claim->lease.token, screeningNowMs());
        throw;
      } catch (const VolumeMemoryError&) {
        store_->release(claim->bag.id, actor, claim->lease.token, screeningNowMs());
        throw ApiError(507, ec::kBusy, "no memory is left for the next bag's volume (--max-volume-memory); retry shortly");
      } catch (const DecodeCancelled&) {
        // The server stops: the bag goes back to its place, never rejected for it.
        store_->release(claim->bag.id, actor, claim->lease.token, screeningNowMs());
        throw ApiError(503, ec::kBusy, "the server is shutting down; take the next bag again shortly");
      } catch (const std::exception& e) {
        const std::string reason = rejectReason(std::string("the scan no longer loads: ") + e.what());
        store_->rejectBag(claim->bag.id, reason, systemActor(), screeningNowMs());
        spdlog::warn("bag {} rejected at assignment: {}", claim->bag.id, reason);
        if (request.bagId) {
          throw ApiError(409, screening::toString(StoreErrorCode::kBagRejected),
                         "bag " + std::to_string(claim->bag.id) + " was rejected: " + reason);
        }
        continue;
      }
      // A slow load (a large scan, a busy decoder) used up part of the lease before the screener saw the bag:
      // the lease counts from now.
      std::int64_t expiresMs = claim->lease.expiresMs;
      if (expiresMs - screeningNowMs() < settings_.leaseMs * 2 / 3) {
        try {
          expiresMs = store_->renewLease(claim->bag.id, actor, claim->lease.token, settings_.leaseMs, screeningNowMs()).expiresMs;
        } catch (const StoreError&) {
          // The lease ran out while the scan loaded and the bag went back to the queue: claim again (the volume
          // is resident now, so the next claim is quick).
          continue;
        }
      }
      wantPrefetch();  // the queue's head moved on
      protocol::NextBagReply reply;
      reply.bag = toMessage(claim->bag);
      reply.volume = volumeIdFor(claim->bag.id);
      reply.lease = protocol::LeaseMessage{claim->lease.token, expiresMs};
      reply.resumed = claim->resumed;
      reply.queues = toMessage(store_->queueCounts());
      // The machine's alarms come with the bag: its search is waited for within its bound (a bag handed out before
      // it ends cannot be decided until it has: decide's alarms_pending).
      const CandidateCache* cache = services_.candidates();
      settleMachineAlarms(claim->bag.id, cache ? cache->settings().waitBound() : std::chrono::milliseconds(0));
      reply.alarms = scannerReports_.alarms(claim->bag.id).alarms;
      return reply;
    }
    throw ApiError(503, ec::kBusy, "the next bags in the queue do not load; they were rejected, retry");
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

protocol::DecisionReply ScreeningService::decide(BagId id, const Identity& caller, const protocol::DecisionRequest& request,
                                                 const std::optional<screening::Viewing>& viewing) {
  audit_.requireWritable();
  const screening::Verdict verdict = request.verdict;
  const screening::Actor actor = storeActor(caller);
  // A scanner's alarms are answered before any verdict (a projected threat's scoring included: the screener is not
  // told which bags carry one). Only the holder learns of them; anyone else gets the store's own refusal.
  try {
    if (const auto bag = store_->getBag(id); bag && bag->holder && bag->holder->user == actor.user) {
      // The machine's alarms are answered like a scanner's: none may still be on its way.
      if (settleMachineAlarms(id, std::chrono::milliseconds(0))) {
        throw ApiError(409, "alarms_pending",
                       "the server's candidate search of bag " + std::to_string(id) +
                           " has not finished; its machine alarms may still come: ask for the bag's alarms again "
                           "shortly, answer them, then decide");
      }
      scannerReports_.checkDecision(id, verdict);
    }
  } catch (const StoreError& e) {
    throwApiError(e);
  }
  const std::shared_ptr<const Projection> tip = residency_.revealTip(id, actor.user, screeningNowMs());
  try {
    if (tip) {
      // Scored, not decided: the lease (checked and extended here) stays the screener's for the real decision.
      const screening::Lease lease = store_->renewLease(id, actor, request.leaseToken, settings_.leaseMs, screeningNowMs());
      const protocol::ThreatResultMessage result = scoreTip(*tip, verdict, request.marks);
      // The session's commands on the bag are in the trail before the score (the lens used before a hit).
      flushAudit();
      json scored{{"threat", tip->threatName},
                  {"hit", result.hit},
                  {"verdict", screening::toString(verdict)},
                  {"marks", request.marks.size()},
                  {"centerMm", json::array({result.centerMm[0], result.centerMm[1], result.centerMm[2]})},
                  {"radiusMm", result.radiusMm}};
      if (result.nearestMarkMm) {
        scored["nearestMark"] = *result.nearestMark;
        scored["nearestMarkMm"] = *result.nearestMarkMm;
        // Where that mark was, so that the statistics know a mark the candidate tour gave (candidate.marked).
        const auto& point = request.marks.at(static_cast<std::size_t>(*result.nearestMark)).pointMm;
        scored["nearestMarkPointMm"] = json::array({point[0], point[1], point[2]});
      }
      store_->appendAudit(screening::AuditEntry{actor, id, "tip.scored", std::move(scored)}, screeningNowMs());
      protocol::DecisionReply reply;
      reply.tip = result;
      reply.leaseExpiresMs = lease.expiresMs;
      if (const auto bag = store_->getBag(id)) reply.bag = toMessage(*bag);
      return reply;
    }
    // The session's records of the bag (its commands, its still frames) precede the decision in the trail.
    flushAudit();
    // A bag whose projected threat was revealed: its time stopped at the scored decision; the reveal, and the
    // look at the bag without the threat after it, are not time on the bag (the viewing tally stopped there too).
    const screening::DecisionOutcome out =
        store_->decide(id, storeActor(caller), request.leaseToken, verdict, toStoreMarks(request.marks),
                       screeningNowMs(), viewing, residency_.timeOnBagStoppedMs(id, actor.user));
    residency_.decided(id);
    wantPrefetch();  // room for the next bags
    protocol::DecisionReply reply;
    reply.decision = toMessage(out.decision);
    reply.bag = toMessage(out.bag);
    return reply;
  } catch (const StoreError& e) {
    if (tip) residency_.unrevealTip(id);  // not scored: the next decision is
    throwApiError(e);
  }
}

protocol::LeaseRenewalReply ScreeningService::renewLease(BagId id, const Identity& caller, const std::string& token) {
  audit_.requireWritable();
  try {
    const screening::Lease lease = store_->renewLease(id, storeActor(caller), token, settings_.leaseMs, screeningNowMs());
    return protocol::LeaseRenewalReply{lease.bagId, lease.expiresMs};
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

// Intake: a read-only store takes no scans.
int ScreeningService::scanInbox() {
  if (readOnly()) return 0;
  return intake_.scanInbox();
}

UploadReply ScreeningService::uploadBag(std::string_view bytes, const std::string& format,
                                       const screening::BagMetadata& metadata, const Identity& caller) {
  audit_.requireWritable();
  return intake_.uploadBag(bytes, format, metadata, caller);
}

UploadReply ScreeningService::uploadBagFiles(const std::vector<UploadedFile>& files,
                                            const screening::BagMetadata& metadata, const Identity& caller) {
  audit_.requireWritable();
  return intake_.uploadBagFiles(files, metadata, caller);
}

// Scanners' reports.
protocol::BagAlarmsReply ScreeningService::bagAlarms(BagId id, const Identity& caller) {
  try {
    if (!store_->getBag(id)) throw ApiError(404, "unknown_bag", "no bag " + std::to_string(id));
    if (!maySee(caller, volumeIdFor(id))) {
      throw ApiError(403, ec::kForbidden,
                     "the alarms of bag " + std::to_string(id) + " are for the screener holding it and supervisors");
    }
    settleMachineAlarms(id, std::chrono::milliseconds(0));
    return scannerReports_.alarms(id);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

protocol::AlarmAnswerReply ScreeningService::answerAlarm(BagId id, const Identity& caller,
                                                         const protocol::AlarmAnswerRequest& request,
                                                         const std::optional<screening::Viewing>& viewing) {
  audit_.requireWritable();
  const screening::Actor actor = storeActor(caller);
  try {
    // The lease proves the holder; an answer is work on the bag, so it runs on.
    store_->renewLease(id, actor, request.leaseToken, settings_.leaseMs, screeningNowMs());
    const std::optional<screening::Bag> bag = store_->getBag(id);
    if (!bag) throw ApiError(404, "unknown_bag", "no bag " + std::to_string(id));
    flushAudit();  // the commands that showed the alarm come before the answer in the trail
    return scannerReports_.answer(*bag, actor, request, viewing);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

std::string ScreeningService::operatorReport(BagId id) {
  try {
    const std::optional<screening::BagHistory> history = store_->bagHistory(id);
    if (!history) throw ApiError(404, "unknown_bag", "no bag " + std::to_string(id));
    return scannerReports_.operatorReport(history->bag, history->decisions);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

std::string ScreeningService::machineReport(BagId id) {
  try {
    const std::optional<screening::Bag> bag = store_->getBag(id);
    if (!bag) throw ApiError(404, "unknown_bag", "no bag " + std::to_string(id));
    settleMachineAlarms(id, std::chrono::milliseconds(0));
    return scannerReports_.machineReport(*bag);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

bool ScreeningService::settleMachineAlarms(BagId id, std::chrono::milliseconds wait) {
  CandidateCache* cache = services_.candidates();
  if (cache == nullptr || !cache->settings().machineAlarms || readOnly()) return false;
  const std::string volume = volumeIdFor(id);
  const CandidateAnswer answer = wait.count() > 0 ? cache->wait(volume, wait) : cache->find(volume);
  if (answer.status == CandidateAnswer::Status::kPending) return true;
  // No calibration, a failed search, a volume not resident: no machine alarms (the search says why in the log and
  // in lens.candidates).
  if (answer.status != CandidateAnswer::Status::kReady) return false;
  ScannerReports::MachineFindings findings;
  findings.algorithm = "unveil candidates " + cache->settings().weightsSource;
  findings.calibration = answer.calibrationSource;
  findings.search = answer.search;
  findings.alarmScore = cache->settings().search.alarmScore;
  findings.dims = answer.dims;
  findings.spacingMm = answer.spacingMm;
  if (const auto projection = residency_.projectedInto(id)) {
    findings.projectedSphereMm = std::pair{projection->sphereCenterMm, projection->sphereRadiusMm};
  }
  scannerReports_.attachMachine(id, findings, systemActor());
  return false;
}

// Residency.
std::size_t ScreeningService::residentBags() const { return residency_.residentBags(); }

std::size_t ScreeningService::activeTips() const { return residency_.activeTips(); }

// Replay.
json ScreeningService::replayFrames(BagId id, const std::optional<std::string>& user) {
  return replay_.frames(id, user);
}

ScreeningService::ReplayedFrame ScreeningService::replayFrame(BagId id, std::int64_t seq, const CallContext& call) {
  return replay_.frame(id, seq, call);
}

// Reports.
json ScreeningService::queueSummary(std::optional<screening::BagStatus> status, std::optional<BagId> afterId,
                                    int limit) {
  return reports_.queueSummary(status, afterId, limit);
}

json ScreeningService::audit(const screening::AuditFilter& filter) { return reports_.audit(filter); }

json ScreeningService::screeners(TimeMs fromMs, TimeMs toMs) { return reports_.screeners(fromMs, toMs); }

json ScreeningService::bagHistory(BagId id) { return reports_.bagHistory(id); }

json ScreeningService::stats(TimeMs fromMs, TimeMs toMs) { return reports_.stats(fromMs, toMs); }

std::string ScreeningService::statsCsv(TimeMs fromMs, TimeMs toMs) { return reports_.statsCsv(fromMs, toMs); }

// The audit writer.
void ScreeningService::appendAudit(const Identity& caller, std::optional<BagId> bag, const std::string& action,
                                   json payload) {
  audit_.append(caller, bag, action, std::move(payload));
}

void ScreeningService::recordLater(const Identity& caller, BagId bag, std::string action, json payload) {
  audit_.recordLater(caller, bag, std::move(action), std::move(payload));
}

void ScreeningService::flushAudit() { audit_.flush(); }

bool ScreeningService::recordAccess(const AccessEvent& event) { return audit_.recordAccess(event); }

json ScreeningService::auditHead() { return audit_.head(); }

json ScreeningService::auditHealth() const { return audit_.health(); }

}  // namespace unveil::session
