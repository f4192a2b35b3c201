// Which bags' volumes are loaded: one load of a bag at a time, eviction of bags nobody holds, prefetching the
// queue's head, and the threats projected into a bag's volume as it loads (threat image projection).
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <string_view>

#include "render/tip/material_calibration.h"
#include "render/tip/projection.h"
#include "screening/screening_store.h"
#include "session/screening_settings.h"

namespace unveil::session {

class Services;

class BagResidency {
 public:
  // `inboxRoot` (canonical, empty for none) confines the inbox's bags' scans as they load.
  BagResidency(const ScreeningSettings& settings, screening::ScreeningStore& store, Services& services,
               std::filesystem::path inboxRoot);
  BagResidency(const BagResidency&) = delete;
  BagResidency& operator=(const BagResidency&) = delete;

  // Loads the bag's scan and registers its volume (evicting bags nobody holds beyond maxResidentBags; ApiError 503
  // when all are held). With `projectFor`, the volume gets a projected threat for that screener (when one fits); a
  // bag that has one already gets it again. With `replace`, a copy resident already is dropped first. Loads of one
  // bag run one at a time (a claim beside a prefetch or a replay), so a replace always drops the copy another load
  // made.
  void makeResident(const screening::Bag& bag, const screening::Actor* projectFor = nullptr, bool replace = false);
  void unload(screening::BagId id);
  std::size_t residentBags() const;
  // One round of prefetching (the watcher thread): see ScreeningSettings::prefetchBags. Ends early once
  // `stopRequested` says so.
  void prefetch(const std::function<bool()>& stopRequested);

  // Before a claim's volume is made resident: drops a threat projected for another claim, or one revealed already
  // (the screener takes the bag back to decide it without the threat), unloading the volume that holds it (audit
  // tip.removed), and draws whether this claim gets one. `replace`: a resident copy (without that threat, or with
  // another) must be loaded afresh.
  struct TipChoice {
    bool project = false;
    bool replace = false;
  };
  TipChoice settleTip(const screening::Claim& claim, const screening::Actor& actor);
  // The threat projected into the bag for `user` and not yet revealed, marked revealed at nowMs (a second decision
  // sent meanwhile is not scored again); null when there is none.
  std::shared_ptr<const Projection> revealTip(screening::BagId id, const std::string& user, screening::TimeMs nowMs);
  // The decision that revealed it was not scored: the next one is.
  void unrevealTip(screening::BagId id);
  // When `user`'s scored decision on the bag revealed its threat, while that claim lasts: the bag's time stops
  // there (the reveal and the decision after it are not time on the bag). nullopt for any other bag.
  std::optional<screening::TimeMs> timeOnBagStoppedMs(screening::BagId id, const std::string& user) const;
  // The bag is decided: its threat is forgotten and its volume unloaded.
  void decided(screening::BagId id);
  // The threats projected into volumes now resident.
  std::size_t activeTips() const;
  // The threat projected into the bag's resident volume, revealed or not; null when there is none.
  std::shared_ptr<const Projection> projectedInto(screening::BagId id) const;

 private:
  void projectInto(const screening::Bag& bag, Volume& volume, const screening::Actor* projectFor);
  // The scan's own calibration, else the --material-scale profile; TipError saying why without either.
  MaterialCalibration calibrationOf(const Volume& volume) const;
  void recordRemoved(screening::BagId id, const std::string& threat, std::string_view why);
  std::filesystem::path confinementFor(const screening::Bag& bag) const;

  const ScreeningSettings& settings_;
  screening::ScreeningStore& store_;
  Services& services_;
  const std::filesystem::path inboxRoot_;

  mutable std::mutex residentMutex_;
  std::deque<screening::BagId> resident_;  // oldest loaded first
  // Bags being made resident: a second load of one waits for the first (a claim beside a prefetch), then finds it
  // registered with every backend (or replaces it), instead of decoding it again and answering before it is there.
  std::mutex loadingMutex_;
  std::condition_variable loadingDone_;
  std::set<screening::BagId> loading_;
  std::set<screening::BagId> prefetchFailed_;  // the watcher thread's

  std::optional<MaterialScale> materialScale_;  // ScreeningSettings::tipMaterialScale, parsed
  // Threats projected into resident volumes, by bag: for whom, and when the screener was told (0: not yet).
  struct ActiveTip {
    std::shared_ptr<const Projection> projection;
    std::string user;
    screening::TimeMs revealedMs = 0;
  };
  // A claim whose threat was revealed and removed, by bag: the holder and when their scored decision was.
  struct StoppedClock {
    std::string user;
    screening::TimeMs stoppedMs = 0;
  };
  mutable std::mutex tipMutex_;
  std::map<screening::BagId, ActiveTip> tips_;
  std::map<screening::BagId, StoppedClock> stoppedClocks_;
  std::mt19937 tipRandom_;
};

}  // namespace unveil::session
