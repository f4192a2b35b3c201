// Thread helpers of the rasteriser: contiguous ranges per thread, the thread count an option asks for.
#pragma once

#include <algorithm>
#include <thread>
#include <vector>

namespace unveil::vector {

// requested <= 0: hardware concurrency.
inline int workerCount(int requested) {
  if (requested > 0) return requested;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

// Runs body(begin, end) over [0, count) split into one contiguous range per thread.
template <typename Body>
void parallelRanges(int count, int threads, Body body) {
  threads = std::max(1, std::min(threads, count));
  if (threads == 1) {
    body(0, count);
    return;
  }
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    const int begin = static_cast<int>(static_cast<long long>(count) * t / threads);
    const int end = static_cast<int>(static_cast<long long>(count) * (t + 1) / threads);
    pool.emplace_back([=] { body(begin, end); });
  }
  for (auto& thread : pool) thread.join();
}

}  // namespace unveil::vector
