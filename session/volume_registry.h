// The volumes a server holds, by id: shared, immutable records that sessions and REST calls keep alive while used.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "render/backend.h"
#include "session/volume_memory.h"

namespace unveil::session {

struct VolumeRecord {
  static constexpr int kHistogramBins = 256;
  VolumeRecord(std::string volumeId, Volume volume);

  std::string id;
  LoadedVolume loaded;
  std::vector<std::uint64_t> histogram;  // kHistogramBins over the normalised value range
  // Set on DELETE; a render that took the record before then skips it.
  std::atomic<bool> removed{false};
  // Backend memory, measured once the backends took the volume.
  std::atomic<std::uint64_t> residentBytes{0};
  // Its share of the host memory budget, given back when the record is freed.
  std::shared_ptr<VolumeMemory::Reservation> memory;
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

 private:
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<VolumeRecord>> volumes_;
};

}  // namespace unveil::session
