// The host memory budget of all volumes and the loads in progress together: loads reserve before they allocate.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>

namespace unveil::session {

// The default capacity: `share` of the machine's physical memory (sysconf), at least 256 MiB.
std::uint64_t defaultVolumeMemoryBytes(double share);

class VolumeMemory {
 public:
  // Bytes held for one volume or load; given back when the last reference goes (a volume's record keeps it, so
  // the bytes return when the volume is really freed, after the renders still using it).
  class Reservation {
   public:
    ~Reservation();
    Reservation(const Reservation&) = delete;
    Reservation& operator=(const Reservation&) = delete;
    std::uint64_t bytes() const { return bytes_; }

   private:
    friend class VolumeMemory;
    struct State;
    Reservation(std::shared_ptr<State> state, std::uint64_t bytes) : state_(std::move(state)), bytes_(bytes) {}
    std::shared_ptr<State> state_;
    std::uint64_t bytes_;
  };

  explicit VolumeMemory(std::uint64_t capacityBytes);
  ~VolumeMemory();

  // Null when the bytes do not fit in what is left.
  std::shared_ptr<Reservation> tryReserve(std::uint64_t bytes);
  std::uint64_t capacityBytes() const;
  std::uint64_t usedBytes() const;
  std::uint64_t availableBytes() const;

 private:
  std::shared_ptr<Reservation::State> state_;
};

}  // namespace unveil::session
