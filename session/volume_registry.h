// The volumes a server holds, by id: shared, immutable records that sessions and REST calls keep alive while used.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "render/backend.h"
#include "render/tip/luggage_look.h"
#include "session/volume_memory.h"

namespace unveil::session {

struct VolumeRecord {
  static constexpr int kHistogramBins = 256;
  // profile: the --material-scale profile, the calibration of a scan whose file carries none (null: none).
  VolumeRecord(std::string volumeId, Volume volume, const MaterialScale* profile = nullptr);

  std::string id;
  LoadedVolume loaded;
  std::vector<std::uint64_t> histogram;  // kHistogramBins over the normalised value range
  // How the volume first shows (defaultView): a calibrated scan's luggage palette, and the box the camera frames,
  // what the scan holds (bricks at or above the calibration's occupied value) or else its whole box.
  std::optional<LuggageLook> luggage;
  BoxMm framedBox;
  // Set on DELETE; a render that took the record before then skips it.
  std::atomic<bool> removed{false};
  // Backend memory, measured once the backends took the volume.
  std::atomic<std::uint64_t> residentBytes{0};
  // Its share of the host memory budget, given back when the record is freed.
  std::shared_ptr<VolumeMemory::Reservation> memory;
  // The lens targets' regions grown in this volume, for every session and path worker (render/lens/lens_auto.h).
  mutable TargetRegionCache targetRegions;
};

using VolumeHandle = std::shared_ptr<const VolumeRecord>;

class VolumeRegistry {
 public:
  // Registers a volume under `preferredId`, or preferredId-2, -3... when taken and uniqueSuffix is set;
  // throws std::invalid_argument when taken otherwise.
  std::shared_ptr<VolumeRecord> add(const std::string& preferredId, Volume volume, bool uniqueSuffix);
  VolumeHandle find(const std::string& id) const;
  std::vector<VolumeHandle> list() const;  // by id
  // Unregisters and marks the record removed; null when unknown.
  std::shared_ptr<VolumeRecord> remove(const std::string& id);
  std::size_t size() const;
  std::uint64_t hostBytes() const;
  // The luggage palette's calibration for volumes added from now on whose files carry none: a --material-scale
  // profile (parseMaterialScale's text; empty: none). Throws TipError for a malformed one.
  void setMaterialProfile(std::string_view profileText);

 private:
  mutable std::mutex mutex_;
  std::optional<MaterialScale> profile_;
  std::map<std::string, std::shared_ptr<VolumeRecord>> volumes_;
};

}  // namespace unveil::session
