// Huge-page advice for large arrays (render/volume/huge_pages.h).
#include "render/volume/huge_pages.h"

#include <atomic>
#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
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

}  // namespace unveil
