// Volume records: brick ranges, the histogram and the first view's palette and box are derived once here, at
// registration.
#include "session/volume_registry.h"

#include <stdexcept>

namespace unveil::session {

VolumeRecord::VolumeRecord(std::string volumeId, Volume volume, const MaterialScale* profile)
    : id(volumeId), loaded(std::move(volumeId), std::move(volume)) {
  histogram = volumeHistogram(loaded.volume, kHistogramBins);
  const Volume& v = loaded.volume;
  luggage = luggageLook(v, profile ? std::optional<MaterialScale>(*profile) : std::nullopt);
  framedBox = BoxMm{{0.f, 0.f, 0.f}, v.extentMm()};
  if (luggage) {
    if (const auto held = occupiedBox(v, loaded.ranges, luggage->occupiedValue)) framedBox = *held;
  }
}

std::shared_ptr<VolumeRecord> VolumeRegistry::add(const std::string& preferredId, Volume volume, bool uniqueSuffix) {
  // The expensive derivations happen before the lock; the id is settled under it.
  std::string id = preferredId;
  std::optional<MaterialScale> profile;
  {
    const std::lock_guard lock(mutex_);
    if (volumes_.count(id) && !uniqueSuffix) throw std::invalid_argument("volume id '" + id + "' is taken");
    for (int n = 2; volumes_.count(id); ++n) id = preferredId + "-" + std::to_string(n);
    profile = profile_;
  }
  auto record = std::make_shared<VolumeRecord>(id, std::move(volume), profile ? &*profile : nullptr);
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

void VolumeRegistry::setMaterialProfile(std::string_view profileText) {
  std::optional<MaterialScale> profile;
  if (!profileText.empty()) profile = parseMaterialScale(profileText);
  const std::lock_guard lock(mutex_);
  profile_ = std::move(profile);
}

std::uint64_t VolumeRegistry::hostBytes() const {
  const std::lock_guard lock(mutex_);
  std::uint64_t total = 0;
  for (const auto& [id, record] : volumes_) total += record->loaded.volume.memoryBytes();
  return total;
}

}  // namespace unveil::session
