// The screening service: store errors turned into API errors, the inbox watcher, uploads, residency of the bags
// being screened, and its replies (PROTOCOL.md section 6) as the typed messages of protocol/screening_messages.h.
#include "session/screening_service.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <random>

#include <spdlog/spdlog.h>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/session_messages.h"
#include "protocol/text_escape.h"
#include "render/image/image.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"
#include "render/tip/materials.h"
#include "render/tip/tip_composite.h"
#include "screening/audit_chain.h"
#include "screening/store_factory.h"
#include "screening/validation.h"
#include "session/api_services.h"
#include "session/frame_pipeline.h"
#include "session/screening_conversion.h"
#include "session/services.h"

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
      intake_(settings_, *store_, services_, [this] { wantPrefetch(); }),
      audit_(*store_, settings_.allowBrokenAudit),
      reports_(*store_) {
  tipRandom_.seed(settings_.tipSeed != 0 ? settings_.tipSeed
                                         : static_cast<std::uint32_t>(std::random_device{}() ^ screeningNowMs()));
  const fs::path& inboxRoot = intake_.inboxRoot();
  spdlog::info("screening store: {} (schema {}), lease {} s, at most {} bag(s) resident{}", store_->describe(),
               store_->schemaVersion(), settings_.leaseMs / 1000, settings_.maxResidentBags,
               inboxRoot.empty() ? std::string() : ", inbox " + inboxRoot.string());
  audit_.verifyAtStart();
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

void ScreeningService::recordLater(const Identity& caller, BagId bag, std::string action, json payload) {
  audit_.recordLater(caller, bag, std::move(action), std::move(payload));
}
void ScreeningService::flushAudit() { audit_.flush(); }
bool ScreeningService::recordAccess(const AccessEvent& event) { return audit_.recordAccess(event); }
json ScreeningService::auditHead() { return audit_.head(); }
json ScreeningService::auditHealth() const { return audit_.health(); }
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
        nextSweep = std::chrono::steady_clock::now() + settings_.sweepInterval;
      }
      prefetch();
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

void ScreeningService::prefetch() {
  const int wanted = std::min(settings_.prefetchBags, settings_.maxResidentBags - 1);
  if (wanted <= 0) return;
  screening::BagFilter filter;
  filter.status = screening::BagStatus::kQueued;
  filter.level = 1;
  filter.limit = wanted;
  for (const screening::Bag& bag : store_->listBags(filter).bags) {
    {
      std::lock_guard lock(residentMutex_);
      if (std::find(resident_.begin(), resident_.end(), bag.id) != resident_.end()) continue;
      // Free room only, one place left for a claim: a prefetch never evicts.
      if (resident_.size() + 2 > static_cast<std::size_t>(settings_.maxResidentBags)) return;
    }
    if (prefetchFailed_.contains(bag.id)) continue;
    {
      std::lock_guard lock(runMutex_);
      if (stopping_) return;
    }
    try {
      // A claim meanwhile loads it itself (with a threat, perhaps, replacing this copy: makeResident).
      makeResident(bag);
      // Taken and decided while its scan loaded: the decision's unload came before the volume was there.
      const std::optional<screening::Bag> now = store_->getBag(bag.id);
      if (!now || now->status == screening::BagStatus::kDecided || now->status == screening::BagStatus::kRejected) {
        unload(bag.id);
        continue;
      }
      spdlog::debug("bag {} prefetched", bag.id);
    } catch (const VolumeMemoryError&) {
      return;  // the budget is for the bags being screened
    } catch (const ApiError&) {
      return;  // no room after all: claims came first
    } catch (const DecodeCancelled&) {
      return;  // the server stops
    } catch (const std::exception& e) {
      // Its claim loads it again and rejects it with the reason; until then it is not tried again here.
      if (prefetchFailed_.size() >= ScreeningSettings::kMaxPrefetchFailures) prefetchFailed_.clear();
      prefetchFailed_.insert(bag.id);
      spdlog::info("bag {} not prefetched: {}", bag.id, e.what());
    }
  }
}

std::size_t ScreeningService::residentBags() const {
  std::lock_guard lock(residentMutex_);
  return resident_.size();
}

int ScreeningService::scanInbox() {
  if (readOnly()) return 0;
  return intake_.scanInbox();
}

fs::path ScreeningService::confinementFor(const screening::Bag& bag) const {
  const fs::path file(bag.filePath);
  if (bag.source == screening::BagSource::kUpload) return file;
  const fs::path& inboxRoot = intake_.inboxRoot();
  if (!inboxRoot.empty() && isWithinConfinement(file, inboxRoot)) return inboxRoot;
  // A bag taken from an inbox this server no longer watches: its own folder.
  return file.parent_path();
}

ScreeningService::TipChoice ScreeningService::settleTip(const screening::Claim& claim, const screening::Actor& actor) {
  bool reload = false;
  bool wanted = false;
  {
    std::lock_guard lock(tipMutex_);
    const auto it = tips_.find(claim.bag.id);
    // A threat stays only with the claim it was projected for, until the screener has been told.
    if (it != tips_.end() && (!claim.resumed || it->second.user != actor.user || it->second.revealed)) {
      tips_.erase(it);
      reload = true;
    }
    if (!claim.resumed && claim.bag.level == 1 && settings_.tipRate > 0) {
      wanted = std::uniform_real_distribution<double>(0.0, 1.0)(tipRandom_) < settings_.tipRate;
    }
  }
  // A copy without (or with another) threat may be resident from an earlier claim, a prefetch or a replay.
  return TipChoice{wanted, reload || wanted};
}

void ScreeningService::projectInto(const screening::Bag& bag, Volume& volume, const screening::Actor* projectFor) {
  std::optional<Projection> kept;
  {
    std::lock_guard lock(tipMutex_);
    const auto it = tips_.find(bag.id);
    if (it != tips_.end()) kept = it->second.projection;
  }
  if (kept) {
    compositeThreatInPlace(volume, *kept);
    return;
  }
  if (projectFor == nullptr) return;
  const screening::Actor tipActor{"tip", screening::Role::kSystem};
  try {
    const MaterialCalibration calibration = calibrationFor(volume);
    const auto& library = threatLibrary();
    std::uint32_t seed = 0;
    std::vector<std::size_t> order(library.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    {
      std::lock_guard lock(tipMutex_);
      seed = static_cast<std::uint32_t>(tipRandom_());
      std::shuffle(order.begin(), order.end(), tipRandom_);
    }
    // A threat too large for this bag gives way to the next one drawn, a few times.
    std::optional<Projection> placed;
    std::string misses;
    for (std::size_t i = 0; i < order.size() && i < ScreeningSettings::kMaxTipThreatsTried && !placed; ++i) {
      try {
        placed = projectThreat(volume, calibration, library[order[i]], seed);
      } catch (const TipError& e) {
        misses += (misses.empty() ? "" : "; ") + std::string(e.what());
      }
    }
    if (!placed) throw TipError(misses);
    Projection projection = std::move(*placed);
    compositeThreatInPlace(volume, projection);
    // Kept for the supervisor and the regulator; the screener sees nothing of it until the decision.
    store_->appendAudit(
        screening::AuditEntry{tipActor, bag.id, "tip.projected",
                              json{{"threat", projection.threatName},
                                   {"for", projectFor->user},
                                   {"seed", seed},
                                   {"centerMm", json::array({projection.sphereCenterMm.x, projection.sphereCenterMm.y,
                                                             projection.sphereCenterMm.z})},
                                   {"radiusMm", projection.sphereRadiusMm},
                                   {"hiddenShare", projection.hiddenShare},
                                   {"calibration", projection.calibrationSource}}},
        screeningNowMs());
    spdlog::info("bag {}: TIP {} projected for {}", bag.id, projection.threatName, projectFor->user);
    std::lock_guard lock(tipMutex_);
    tips_[bag.id] = ActiveTip{std::move(projection), projectFor->user, false};
  } catch (const TipError& e) {
    // No calibration for the scan, or no room for the threat: the bag is screened as it is.
    store_->appendAudit(screening::AuditEntry{tipActor, bag.id, "tip.skipped", json{{"reason", e.what()}}}, screeningNowMs());
    spdlog::info("bag {}: no TIP ({})", bag.id, e.what());
  }
}

std::size_t ScreeningService::activeTips() const {
  std::lock_guard lock(tipMutex_);
  return tips_.size();
}

void ScreeningService::makeResident(const screening::Bag& bag, const screening::Actor* projectFor, bool replace) {
  const std::string volumeId = volumeIdFor(bag.id);
  {
    std::unique_lock lock(loadingMutex_);
    loadingDone_.wait(lock, [&] { return !loading_.contains(bag.id); });
    loading_.insert(bag.id);
  }
  struct Loaded {
    ScreeningService& service;
    BagId id;
    ~Loaded() {
      {
        std::lock_guard lock(service.loadingMutex_);
        service.loading_.erase(id);
      }
      service.loadingDone_.notify_all();
    }
  } loaded{*this, bag.id};
  if (replace) unload(bag.id);
  std::vector<BagId> evict;
  {
    std::lock_guard lock(residentMutex_);
    const auto at = std::find(resident_.begin(), resident_.end(), bag.id);
    if (at != resident_.end() && services_.volumes().find(volumeId)) return;
    if (at != resident_.end()) resident_.erase(at);
    // Room for one more: the oldest bags that nobody holds any more leave first.
    const TimeMs now = screeningNowMs();
    std::size_t count = resident_.size();
    for (const BagId id : resident_) {
      if (count < static_cast<std::size_t>(settings_.maxResidentBags)) break;
      const auto stored = store_->getBag(id);
      const bool held = stored && stored->holder && stored->holder->leaseExpiresMs > now;
      if (!held) {
        evict.push_back(id);
        --count;
      }
    }
    if (count >= static_cast<std::size_t>(settings_.maxResidentBags)) {
      throw ApiError(503, ec::kBusy,
                     "all " + std::to_string(settings_.maxResidentBags) +
                         " resident bags are being screened (--max-resident-bags); retry shortly");
    }
  }
  for (const BagId id : evict) unload(id);
  std::shared_ptr<VolumeMemory::Reservation> reservation;
  Volume volume = services_.decodeFile(bag.filePath, confinementFor(bag), reservation);
  projectInto(bag, volume, projectFor);
  volume.name = "bag " + std::to_string(bag.id);
  volume.provenance.source = std::string(screening::toString(bag.source));
  const std::string name = volume.name;
  try {
    services_.registerVolume(volumeId, std::move(volume), false, std::move(reservation));
  } catch (const ApiError& e) {
    // Another request for the same bag registered it first; a volume of another origin under the id is an error.
    const VolumeHandle taken = services_.volumes().find(volumeId);
    if (e.status() != 409 || !taken || taken->loaded.volume.name != name) {
      throw ApiError(500, ec::kInternal, "the volume id " + volumeId + " is taken by another volume");
    }
  }
  std::lock_guard lock(residentMutex_);
  if (std::find(resident_.begin(), resident_.end(), bag.id) == resident_.end()) resident_.push_back(bag.id);
}

void ScreeningService::unload(BagId id) {
  {
    std::lock_guard lock(residentMutex_);
    const auto at = std::find(resident_.begin(), resident_.end(), id);
    if (at == resident_.end()) return;
    resident_.erase(at);
  }
  try {
    services_.deleteVolume(volumeIdFor(id));
  } catch (const ApiError&) {
    // Deleted already (DELETE /api/v1/volumes by an administrator).
  }
}

json ScreeningService::uploadBag(std::string_view bytes, const std::string& format,
                                 const screening::BagMetadata& metadata, const Identity& caller) {
  audit_.requireWritable();
  return intake_.uploadBag(bytes, format, metadata, caller);
}

protocol::NextBagReply ScreeningService::nextBag(const Identity& caller, const protocol::NextBagRequest& request) {
  audit_.requireWritable();
  const screening::Actor actor = storeActor(caller);
  try {
    for (int attempt = 0; attempt < ScreeningSettings::kMaxLoadAttemptsPerClaim; ++attempt) {
      const auto claim = store_->claimNext(actor, request.level, settings_.leaseMs, screeningNowMs());
      if (!claim) {
        protocol::NextBagReply none;
        none.queues = toMessage(store_->queueCounts());
        return none;
      }
      try {
        const TipChoice tip = settleTip(*claim, actor);
        makeResident(claim->bag, tip.project ? &actor : nullptr, tip.replace);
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
      return reply;
    }
    throw ApiError(503, ec::kBusy, "the next bags in the queue do not load; they were rejected, retry");
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

protocol::DecisionReply ScreeningService::decide(BagId id, const Identity& caller, const protocol::DecisionRequest& request) {
  audit_.requireWritable();
  const screening::Verdict verdict = request.verdict;
  const screening::Actor actor = storeActor(caller);
  std::optional<Projection> tip;
  {
    std::lock_guard lock(tipMutex_);
    const auto it = tips_.find(id);
    if (it != tips_.end() && it->second.user == actor.user && !it->second.revealed) {
      // Taken at once: a second decision sent meanwhile is not scored again.
      tip = it->second.projection;
      it->second.revealed = true;
    }
  }
  const auto unreveal = [&] {
    std::lock_guard lock(tipMutex_);
    if (const auto it = tips_.find(id); it != tips_.end()) it->second.revealed = false;
  };
  try {
    if (tip) {
      // Scored, not decided: the lease (checked and extended here) stays the screener's for the real decision.
      const screening::Lease lease = store_->renewLease(id, actor, request.leaseToken, settings_.leaseMs, screeningNowMs());
      bool hit = false;
      for (const auto& mark : request.marks) {
        const Vec3f point{static_cast<float>(mark.pointMm[0]), static_cast<float>(mark.pointMm[1]),
                          static_cast<float>(mark.pointMm[2])};
        hit = hit || (verdict == screening::Verdict::kSuspect && isHit(*tip, point));
      }
      // The session's commands on the bag are in the trail before the score (the lens used before a hit).
      flushAudit();
      const ThreatModel* threat = findThreat(tip->threatName);
      const std::string title = threat != nullptr ? threat->title : tip->threatName;
      const json where = json::array({tip->sphereCenterMm.x, tip->sphereCenterMm.y, tip->sphereCenterMm.z});
      store_->appendAudit(screening::AuditEntry{actor, id, "tip.scored",
                                                json{{"threat", tip->threatName},
                                                     {"hit", hit},
                                                     {"verdict", screening::toString(verdict)},
                                                     {"marks", request.marks.size()},
                                                     {"centerMm", where},
                                                     {"radiusMm", tip->sphereRadiusMm}}},
                          screeningNowMs());
      protocol::DecisionReply reply;
      reply.tip = protocol::ThreatResultMessage{tip->threatName,
                                                title,
                                                hit,
                                                {tip->sphereCenterMm.x, tip->sphereCenterMm.y, tip->sphereCenterMm.z},
                                                tip->sphereRadiusMm,
                                                "TIP: " + title + " was projected here"};
      reply.leaseExpiresMs = lease.expiresMs;
      if (const auto bag = store_->getBag(id)) reply.bag = toMessage(*bag);
      return reply;
    }
    // The session's records of the bag (its commands, its still frames) precede the decision in the trail.
    flushAudit();
    const screening::DecisionOutcome out =
        store_->decide(id, storeActor(caller), request.leaseToken, verdict, toStoreMarks(request.marks), screeningNowMs());
    // Decided here: the next eyes (level 2) load it again when they take it, without any projected threat.
    {
      std::lock_guard lock(tipMutex_);
      tips_.erase(id);
    }
    unload(id);
    wantPrefetch();  // room for the next bags
    protocol::DecisionReply reply;
    reply.decision = toMessage(out.decision);
    reply.bag = toMessage(out.bag);
    return reply;
  } catch (const StoreError& e) {
    if (tip) unreveal();  // not scored: the next decision is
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

json ScreeningService::replayFrames(BagId id, const std::optional<std::string>& user) {
  try {
    if (!store_->getBag(id)) {
      throw ApiError(404, screening::toString(StoreErrorCode::kUnknownBag), "no bag " + std::to_string(id));
    }
    screening::AuditFilter filter;
    filter.bagId = id;
    filter.user = user;
    filter.limit = screening::kMaxPageLimit;
    json frames = json::array();
    std::size_t read = 0;
    bool truncated = false;
    while (!truncated) {
      const std::vector<screening::AuditRecord> page = store_->listAudit(filter);
      for (const screening::AuditRecord& record : page) {
        std::optional<RecordedStill> still;
        try {
          still = recordedStill(record, services_.limits().protocol);
        } catch (const std::invalid_argument& e) {
          frames.push_back(json{{"seq", record.seq}, {"timeMs", record.timeMs}, {"user", record.user}, {"error", e.what()}});
          continue;
        }
        if (!still) continue;
        if (frames.size() >= ScreeningSettings::kMaxReplayFrames) {
          truncated = true;
          break;
        }
        frames.push_back(json{{"seq", still->seq},
                              {"timeMs", still->timeMs},
                              {"user", still->user},
                              {"frameId", still->frameId},
                              {"width", still->view.width},
                              {"height", still->view.height},
                              {"pixelSha256", still->pixelSha256}});
      }
      read += page.size();
      if (static_cast<int>(page.size()) < filter.limit) break;
      truncated = truncated || read >= ScreeningSettings::kMaxReplayAuditRecords;
      filter.afterSeq = page.back().seq;
    }
    return json{{"bag", id}, {"volume", volumeIdFor(id)}, {"frames", std::move(frames)}, {"truncated", truncated}};
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

ScreeningService::ReplayedFrame ScreeningService::replayFrame(BagId id, std::int64_t seq, const CallContext& call) {
  std::optional<screening::Bag> bag;
  std::optional<RecordedStill> still;
  try {
    bag = store_->getBag(id);
    if (!bag) throw ApiError(404, screening::toString(StoreErrorCode::kUnknownBag), "no bag " + std::to_string(id));
    screening::AuditFilter filter;
    filter.bagId = id;
    filter.afterSeq = seq - 1;
    filter.limit = 1;
    const std::vector<screening::AuditRecord> page = store_->listAudit(filter);
    if (!page.empty() && page.front().seq == seq) still = recordedStill(page.front(), services_.limits().protocol);
  } catch (const StoreError& e) {
    throwApiError(e);
  } catch (const std::invalid_argument& e) {
    throw ApiError(422, ec::kInvalidField, e.what(), "seq");
  }
  if (!still) {
    throw ApiError(404, ec::kNotFound,
                   "bag " + std::to_string(id) + " has no still frame record " + std::to_string(seq), "seq");
  }
  try {
    makeResident(*bag);
  } catch (const ApiError&) {
    throw;
  } catch (const VolumeMemoryError&) {
    throw ApiError(507, ec::kBusy, "no memory is left for the bag's volume (--max-volume-memory); retry shortly");
  } catch (const DecodeCancelled&) {
    throw ApiError(503, ec::kBusy, "the server is shutting down; retry shortly");
  } catch (const std::exception& e) {
    throw ApiError(409, screening::toString(StoreErrorCode::kBagRejected),
                   std::string("the bag's scan no longer loads: ") + e.what());
  }
  protocol::RenderRequest request;
  request.volume = volumeIdFor(id);
  request.view = still->view;
  request.format = protocol::ImageFormat::kPng;
  ReplayedFrame out;
  out.png = services_.render(request, call);
  out.replayedSha256 = pixelsSha256(decodePng(out.png.bytes));
  out.still = std::move(*still);
  return out;
}

json ScreeningService::queueSummary(std::optional<screening::BagStatus> status, std::optional<BagId> afterId,
                                    int limit) {
  return reports_.queueSummary(status, afterId, limit);
}

json ScreeningService::audit(const screening::AuditFilter& filter) { return reports_.audit(filter); }

json ScreeningService::screeners(TimeMs fromMs, TimeMs toMs) { return reports_.screeners(fromMs, toMs); }

json ScreeningService::bagHistory(BagId id) { return reports_.bagHistory(id); }

json ScreeningService::stats(TimeMs fromMs, TimeMs toMs) { return reports_.stats(fromMs, toMs); }

std::string ScreeningService::statsCsv(TimeMs fromMs, TimeMs toMs) { return reports_.statsCsv(fromMs, toMs); }

void ScreeningService::appendAudit(const Identity& caller, std::optional<BagId> bag, const std::string& action,
                                   json payload) {
  audit_.append(caller, bag, action, std::move(payload));
}
}  // namespace unveil::session
