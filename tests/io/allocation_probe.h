// Largest single heap allocation while a probe is alive: shows that a loader refused a file before allocating.
#pragma once

#include <cstddef>

namespace unveil::test {

// This test binary replaces the global operator new (allocation_probe.cpp) to record, while a probe lives, the
// largest block requested through it (std::vector, std::string and the loaders' volumes all allocate there).
// One probe at a time.
class LargestAllocation {
 public:
  LargestAllocation();
  ~LargestAllocation();
  LargestAllocation(const LargestAllocation&) = delete;
  LargestAllocation& operator=(const LargestAllocation&) = delete;
  std::size_t bytes() const;
};

}  // namespace unveil::test
