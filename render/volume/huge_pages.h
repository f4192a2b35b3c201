// Large voxel arrays and tables backed by huge pages where the system offers them.
#pragma once

#include <cstddef>

namespace unveil {

// Arrays at least this large are advised; smaller ones gain little.
constexpr std::size_t kMinHugePageAdviceBytes = std::size_t{8} << 20;

// Asks the kernel to back [data, data + bytes) with huge pages (Linux's transparent huge pages, which a system in
// "madvise" mode gives only where asked): memory not yet touched is then faulted in 2 MiB at a time instead of
// 4 KiB, and the renderer's scattered reads of a volume and its tables miss the TLB less. Only the 2 MiB-aligned
// interior is advised. Call it before the memory is first written. Nothing happens below kMinHugePageAdviceBytes,
// where the system has no huge pages, or while setHugePageAdvice(false) holds; the contents are never changed.
void adviseHugePages(void* data, std::size_t bytes) noexcept;

// On by default; off, adviseHugePages does nothing (benchmarks compare the two in one run).
void setHugePageAdvice(bool on) noexcept;
bool hugePageAdvice() noexcept;

}  // namespace unveil
