// Huge-page advice for large arrays (render/volume/huge_pages.h).
#include "render/volume/huge_pages.h"

#include <atomic>
#include <cstdint>

#include "render/volume/parallel_ranges.h"

#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace unveil {

namespace {
std::atomic<bool> adviceOn{true};
constexpr std::uintptr_t kHugePageBytes = std::uintptr_t{2} << 20;
}  // namespace

void setHugePageAdvice(bool on) noexcept { adviceOn.store(on, std::memory_order_relaxed); }
bool hugePageAdvice() noexcept { return adviceOn.load(std::memory_order_relaxed); }

void adviseHugePages(void* data, std::size_t bytes) noexcept {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (data == nullptr || bytes < kMinHugePageAdviceBytes || !hugePageAdvice()) return;
  const auto begin = reinterpret_cast<std::uintptr_t>(data);
  const std::uintptr_t first = (begin + kHugePageBytes - 1) & ~(kHugePageBytes - 1);
  const std::uintptr_t last = (begin + bytes) & ~(kHugePageBytes - 1);
  if (last <= first) return;
  // Advice only: a kernel without huge pages refuses it, and the memory stays as it was.
  (void)madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
#else
  (void)data;
  (void)bytes;
#endif
}

void faultInMemory(void* data, std::size_t bytes, int threads) noexcept {
#if defined(__linux__)
#if defined(MADV_POPULATE_WRITE)
  constexpr int kPopulateWrite = MADV_POPULATE_WRITE;
#else
  constexpr int kPopulateWrite = 23;  // Linux's value since 5.14, where the C library's headers are older
#endif
  if (data == nullptr || bytes < kMinParallelFaultBytes || !hugePageAdvice()) return;
  const long page = sysconf(_SC_PAGESIZE);
  if (page <= 0) return;
  const auto pageBytes = static_cast<std::uintptr_t>(page);
  const auto begin = reinterpret_cast<std::uintptr_t>(data);
  // Whole pages only: the partial pages at the ends are the allocator's, and faulted in by the first write.
  const std::uintptr_t first = (begin + pageBytes - 1) & ~(pageBytes - 1);
  const std::uintptr_t last = (begin + bytes) & ~(pageBytes - 1);
  if (last <= first) return;
  const std::int64_t pages = static_cast<std::int64_t>((last - first) / pageBytes);
  const std::int64_t pagesPerThread = static_cast<std::int64_t>(kParallelFaultBytesPerThread / pageBytes);
  try {
    runWorkers(passThreads(threads, pages, pages, pagesPerThread), [&](int worker, int workers) {
      const auto [b, e] = rangeOf(pages, workers, worker);
      if (e <= b) return;
      // Advice only: a kernel without it refuses it (EINVAL), and the pages are faulted in by their first write.
      (void)madvise(reinterpret_cast<void*>(first + static_cast<std::uintptr_t>(b) * pageBytes),
                    static_cast<std::size_t>(e - b) * pageBytes, kPopulateWrite);
    });
  } catch (...) {
    // No thread to be had: the first write faults the pages in.
  }
#else
  (void)data;
  (void)bytes;
  (void)threads;
#endif
}

}  // namespace unveil
