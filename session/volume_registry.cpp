// Volume records: brick ranges and the histogram are derived once here, at registration.
#include "session/volume_registry.h"

#include <stdexcept>

namespace unveil::session {

VolumeRecord::VolumeRecord(std::string volumeId, Volume volume)
    : id(volumeId), loaded(std::move(volumeId), std::move(volume)) {
  histogram = volumeHistogram(loaded.volume, kHistogramBins);
}

std::shared_ptr<VolumeRecord> VolumeRegistry::add(const std::string& preferredId, Volume volume, bool uniqueSuffix) {
  // The expensive derivations happen before the lock; the id is settled under it.
  std::string id = preferredId;
  {
    const std::lock_guard lock(mutex_);
    if (volumes_.count(id) && !uniqueSuffix) throw std::invalid_argument("volume id '" + id + "' is taken");
    for (int n = 2; volumes_.count(id); ++n) id = preferredId + "-" + std::to_string(n);
  }
  auto record = std::make_shared<VolumeRecord>(id, std::move(volume));
  const std::lock_guard lock(mutex_);
  if (volumes_.count(id)) {
    if (!uniqueSuffix) throw std::invalid_argument("volume id '" + id + "' is taken");
    std::string free = preferredId;
    for (int n = 2; volumes_.count(free); ++n) free = preferredId + "-" + std::to_string(n);
    record->id = free;
    record->loaded.id = free;
    id = free;
  }
  volumes_[id] = record;
  return record;
}

VolumeHandle VolumeRegistry::find(const std::string& id) const {
  const std::lock_guard lock(mutex_);
  const auto it = volumes_.find(id);
  return it == volumes_.end() ? nullptr : it->second;
}

std::vector<VolumeHandle> VolumeRegistry::list() const {
  const std::lock_guard lock(mutex_);
  std::vector<VolumeHandle> out;
  for (const auto& [id, record] : volumes_) out.push_back(record);
  return out;
}

std::shared_ptr<VolumeRecord> VolumeRegistry::remove(const std::string& id) {
  const std::lock_guard lock(mutex_);
  const auto it = volumes_.find(id);
  if (it == volumes_.end()) return nullptr;
  auto record = it->second;
  volumes_.erase(it);
  record->removed = true;
  return record;
}

std::size_t VolumeRegistry::size() const {
  const std::lock_guard lock(mutex_);
  return volumes_.size();
}

std::uint64_t VolumeRegistry::hostBytes() const {
  const std::lock_guard lock(mutex_);
  std::uint64_t total = 0;
  for (const auto& [id, record] : volumes_) total += record->loaded.volume.memoryBytes();
  return total;
}

}  // namespace unveil::session
