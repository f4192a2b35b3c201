// The volume memory budget: one counter under a mutex, shared with its reservations.
#include "session/volume_memory.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace unveil::session {

struct VolumeMemory::Reservation::State {
  std::mutex mutex;
  std::uint64_t capacity = 0;
  std::uint64_t used = 0;
};

std::uint64_t defaultVolumeMemoryBytes(double share) {
  constexpr std::uint64_t kFloorBytes = 256ull << 20;
  const long pages = sysconf(_SC_PHYS_PAGES);
  const long pageBytes = sysconf(_SC_PAGESIZE);
  if (pages <= 0 || pageBytes <= 0) return kFloorBytes;
  const double total = static_cast<double>(pages) * static_cast<double>(pageBytes);
  return std::max(kFloorBytes, static_cast<std::uint64_t>(std::floor(total * std::clamp(share, 0.0, 1.0))));
}

VolumeMemory::Reservation::~Reservation() {
  const std::lock_guard lock(state_->mutex);
  state_->used -= std::min(state_->used, bytes_);
}

VolumeMemory::VolumeMemory(std::uint64_t capacityBytes) : state_(std::make_shared<Reservation::State>()) {
  state_->capacity = capacityBytes;
}

VolumeMemory::~VolumeMemory() = default;

std::shared_ptr<VolumeMemory::Reservation> VolumeMemory::tryReserve(std::uint64_t bytes) {
  {
    const std::lock_guard lock(state_->mutex);
    if (bytes > state_->capacity - state_->used) return nullptr;
    state_->used += bytes;
  }
  return std::shared_ptr<Reservation>(new Reservation(state_, bytes));
}

std::uint64_t VolumeMemory::capacityBytes() const {
  const std::lock_guard lock(state_->mutex);
  return state_->capacity;
}

std::uint64_t VolumeMemory::usedBytes() const {
  const std::lock_guard lock(state_->mutex);
  return state_->used;
}

std::uint64_t VolumeMemory::availableBytes() const {
  const std::lock_guard lock(state_->mutex);
  return state_->capacity - state_->used;
}

}  // namespace unveil::session
