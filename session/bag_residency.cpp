// Residency of the bags being screened: their volumes loaded and evicted within --max-resident-bags, the queue's
// head prefetched, and a threat from the library projected into a level-1 claim's volume as it loads.
#include "session/bag_residency.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <vector>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "protocol/errors.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"
#include "render/tip/materials.h"
#include "render/tip/tip_composite.h"
#include "session/api_services.h"
#include "session/screening_terms.h"
#include "session/services.h"

namespace unveil::session {

namespace fs = std::filesystem;
namespace ec = protocol::error_code;
using nlohmann::json;
using screening::BagId;
using screening::TimeMs;

namespace {

json vecJson(Vec3f v) { return json::array({v.x, v.y, v.z}); }
json vecJson(Vec3i v) { return json::array({v.x, v.y, v.z}); }

}  // namespace

BagResidency::BagResidency(const ScreeningSettings& settings, screening::ScreeningStore& store, Services& services,
                           fs::path inboxRoot)
    : settings_(settings), store_(store), services_(services), inboxRoot_(std::move(inboxRoot)) {
  if (!settings_.tipMaterialScale.empty()) materialScale_ = parseMaterialScale(settings_.tipMaterialScale);
  tipRandom_.seed(settings_.tipSeed != 0 ? settings_.tipSeed
                                         : static_cast<std::uint32_t>(std::random_device{}() ^ screeningNowMs()));
}

void BagResidency::prefetch(const std::function<bool()>& stopRequested) {
  const int wanted = std::min(settings_.prefetchBags, settings_.maxResidentBags - 1);
  if (wanted <= 0) return;
  screening::BagFilter filter;
  filter.status = screening::BagStatus::kQueued;
  filter.level = 1;
  filter.limit = wanted;
  for (const screening::Bag& bag : store_.listBags(filter).bags) {
    {
      std::lock_guard lock(residentMutex_);
      if (std::find(resident_.begin(), resident_.end(), bag.id) != resident_.end()) continue;
      // Free room only, one place left for a claim: a prefetch never evicts.
      if (resident_.size() + 2 > static_cast<std::size_t>(settings_.maxResidentBags)) return;
    }
    if (prefetchFailed_.contains(bag.id)) continue;
    if (stopRequested()) return;
    try {
      // A claim meanwhile loads it itself (with a threat, perhaps, replacing this copy: makeResident).
      makeResident(bag);
      // Taken and decided while its scan loaded: the decision's unload came before the volume was there.
      const std::optional<screening::Bag> now = store_.getBag(bag.id);
      if (!now || now->status == screening::BagStatus::kDecided || now->status == screening::BagStatus::kRejected) {
        unload(bag.id);
        continue;
      }
      // Its first frame then waits for no table of the CPU's (a claim of a bag not loaded ahead builds them there).
      try {
        services_.prepareTables(volumeIdOfBag(bag.id));
      } catch (const std::exception& e) {
        spdlog::info("bag {} prefetched, its tables not built ahead: {}", bag.id, e.what());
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

std::size_t BagResidency::residentBags() const {
  std::lock_guard lock(residentMutex_);
  return resident_.size();
}

fs::path BagResidency::confinementFor(const screening::Bag& bag) const {
  const fs::path file(bag.filePath);
  if (bag.source == screening::BagSource::kUpload) return file;
  if (!inboxRoot_.empty() && isWithinConfinement(file, inboxRoot_)) return inboxRoot_;
  // A bag taken from an inbox this server no longer watches: its own folder.
  return file.parent_path();
}

BagResidency::TipChoice BagResidency::settleTip(const screening::Claim& claim, const screening::Actor& actor) {
  std::optional<std::string> removed;
  bool rescreen = false;
  bool wanted = false;
  {
    std::lock_guard lock(tipMutex_);
    const auto it = tips_.find(claim.bag.id);
    // A threat stays only with the claim it was projected for, until the screener has been told.
    const bool sameClaim = it != tips_.end() && claim.resumed && it->second.user == actor.user;
    if (it != tips_.end() && (!sameClaim || it->second.revealedMs != 0)) {
      // Revealed: the screener takes the bag back to decide it without the threat; their time on it stopped at the
      // scored decision.
      rescreen = sameClaim;
      if (rescreen) stoppedClocks_[claim.bag.id] = StoppedClock{actor.user, it->second.revealedMs};
      removed = it->second.projection->threatName;
      tips_.erase(it);
    }
    const auto stopped = stoppedClocks_.find(claim.bag.id);
    if (stopped != stoppedClocks_.end() && (!claim.resumed || stopped->second.user != actor.user)) {
      stoppedClocks_.erase(stopped);
    }
    if (!claim.resumed && claim.bag.level == 1 && settings_.tipRate > 0) {
      wanted = std::uniform_real_distribution<double>(0.0, 1.0)(tipRandom_) < settings_.tipRate;
    }
  }
  if (removed) {
    // Out of every backend before the trail says so: no frame after tip.removed shows the threat.
    unload(claim.bag.id);
    recordRemoved(claim.bag.id, *removed, rescreen ? "revealed; the bag goes back to its screener without it"
                                                   : "the claim it was projected for ended");
  }
  // A copy without (or with another) threat may be resident from an earlier claim, a prefetch or a replay.
  return TipChoice{wanted, removed.has_value() || wanted};
}

void BagResidency::recordRemoved(BagId id, const std::string& threat, std::string_view why) {
  store_.appendAudit(screening::AuditEntry{screening::Actor{"tip", screening::Role::kSystem}, id, "tip.removed",
                                           json{{"threat", threat}, {"why", why}}},
                     screeningNowMs());
}

MaterialCalibration BagResidency::calibrationOf(const Volume& volume) const {
  if (auto own = calibrationFromProvenance(volume)) return *own;
  // The scan says nothing of its values: the operator's profile, or TipError naming --material-scale.
  return calibrationFor(volume, materialScale_);
}

void BagResidency::projectInto(const screening::Bag& bag, Volume& volume, const screening::Actor* projectFor) {
  std::shared_ptr<const Projection> kept;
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
    const MaterialCalibration calibration = calibrationOf(volume);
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
    // Kept for the supervisor and the regulator; the screener sees nothing of it until the decision. Enough to
    // project it again (unveil replay): the threat, the seed and the view it hides from, through the same
    // calibration; the box and its digest tell whether that gave the same voxels.
    json payload{{"threat", projection.threatName},
                 {"for", projectFor->user},
                 {"seed", seed},
                 {"towardsViewer", vecJson(projection.towardsViewer)},
                 {"centerMm", vecJson(projection.sphereCenterMm)},
                 {"radiusMm", projection.sphereRadiusMm},
                 {"anchorMm", vecJson(projection.anchorMm)},
                 {"pose", {{"centerMm", vecJson(projection.pose.centerMm)},
                           {"axisX", vecJson(projection.pose.axisX)},
                           {"axisY", vecJson(projection.pose.axisY)},
                           {"axisZ", vecJson(projection.pose.axisZ)}}},
                 {"originVoxel", vecJson(projection.originVoxel)},
                 {"sizeVoxels", vecJson(projection.sizeVoxels)},
                 {"solidVoxels", projection.solidVoxels},
                 {"digest", projectionDigest(projection)},
                 {"hiddenShare", projection.hiddenShare},
                 {"calibration", projection.calibrationSource}};
    if (calibration.source() == kMaterialScaleSource) payload["materialScale"] = settings_.tipMaterialScale;
    store_.appendAudit(screening::AuditEntry{tipActor, bag.id, "tip.projected", std::move(payload)}, screeningNowMs());
    spdlog::info("bag {}: TIP {} projected for {}", bag.id, projection.threatName, projectFor->user);
    std::lock_guard lock(tipMutex_);
    tips_[bag.id] = ActiveTip{std::make_shared<const Projection>(std::move(projection)), projectFor->user, 0};
  } catch (const TipError& e) {
    // No calibration for the scan, or no room for the threat: the bag is screened as it is.
    store_.appendAudit(screening::AuditEntry{tipActor, bag.id, "tip.skipped", json{{"reason", e.what()}}}, screeningNowMs());
    spdlog::info("bag {}: no TIP ({})", bag.id, e.what());
  }
}

std::size_t BagResidency::activeTips() const {
  std::lock_guard lock(tipMutex_);
  return tips_.size();
}

std::shared_ptr<const Projection> BagResidency::projectedInto(screening::BagId id) const {
  std::lock_guard lock(tipMutex_);
  const auto it = tips_.find(id);
  return it == tips_.end() ? nullptr : it->second.projection;
}

void BagResidency::makeResident(const screening::Bag& bag, const screening::Actor* projectFor, bool replace) {
  const std::string volumeId = volumeIdOfBag(bag.id);
  {
    std::unique_lock lock(loadingMutex_);
    loadingDone_.wait(lock, [&] { return !loading_.contains(bag.id); });
    loading_.insert(bag.id);
  }
  struct Loaded {
    BagResidency& residency;
    BagId id;
    ~Loaded() {
      {
        std::lock_guard lock(residency.loadingMutex_);
        residency.loading_.erase(id);
      }
      residency.loadingDone_.notify_all();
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
      const auto stored = store_.getBag(id);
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

void BagResidency::unload(BagId id) {
  {
    std::lock_guard lock(residentMutex_);
    const auto at = std::find(resident_.begin(), resident_.end(), id);
    if (at == resident_.end()) return;
    resident_.erase(at);
  }
  try {
    services_.deleteVolume(volumeIdOfBag(id));
  } catch (const ApiError&) {
    // Deleted already (DELETE /api/v1/volumes by an administrator).
  }
}

std::shared_ptr<const Projection> BagResidency::revealTip(BagId id, const std::string& user, TimeMs nowMs) {
  std::lock_guard lock(tipMutex_);
  const auto it = tips_.find(id);
  if (it == tips_.end() || it->second.user != user || it->second.revealedMs != 0) return nullptr;
  it->second.revealedMs = std::max<TimeMs>(nowMs, 1);
  return it->second.projection;
}

void BagResidency::unrevealTip(BagId id) {
  std::lock_guard lock(tipMutex_);
  if (const auto it = tips_.find(id); it != tips_.end()) it->second.revealedMs = 0;
}

std::optional<TimeMs> BagResidency::timeOnBagStoppedMs(BagId id, const std::string& user) const {
  std::lock_guard lock(tipMutex_);
  // Decided straight after the reveal (over REST, without taking the bag back), or after taking it back.
  if (const auto it = tips_.find(id); it != tips_.end() && it->second.user == user && it->second.revealedMs != 0) {
    return it->second.revealedMs;
  }
  if (const auto it = stoppedClocks_.find(id); it != stoppedClocks_.end() && it->second.user == user) {
    return it->second.stoppedMs;
  }
  return std::nullopt;
}

void BagResidency::decided(BagId id) {
  // The next eyes (level 2) load the bag again when they take it, without any projected threat.
  std::optional<std::string> removed;
  {
    std::lock_guard lock(tipMutex_);
    if (const auto it = tips_.find(id); it != tips_.end()) {
      removed = it->second.projection->threatName;
      tips_.erase(it);
    }
    stoppedClocks_.erase(id);
  }
  unload(id);
  if (removed) recordRemoved(id, *removed, "the bag was decided");
}

}  // namespace unveil::session
