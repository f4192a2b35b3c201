// Heap allocations while a probe is alive: the largest single block (shows that a loader refused a file before
// allocating) and the bytes still held when it ends (shows that a refused load leaked nothing).
#pragma once

#include <cstddef>
#include <cstdint>

namespace unveil::test {

// This test binary replaces the global operator new and delete (allocation_probe.cpp) to record, while a probe
// lives, the largest block requested through them (std::vector, std::string, the loaders' volumes, OpenVDB's and
// GDCM's nodes all allocate there) and the bytes of those blocks not yet freed. One probe at a time.
class AllocationProbe {
 public:
  AllocationProbe();
  ~AllocationProbe();
  AllocationProbe(const AllocationProbe&) = delete;
  AllocationProbe& operator=(const AllocationProbe&) = delete;
  std::size_t largestBytes() const;
  // Bytes allocated since the probe began and not freed since.
  std::int64_t liveBytes() const;
};

// The largest-block view alone, for tests that need only that.
class LargestAllocation {
 public:
  std::size_t bytes() const { return probe_.largestBytes(); }

 private:
  AllocationProbe probe_;
};

}  // namespace unveil::test
