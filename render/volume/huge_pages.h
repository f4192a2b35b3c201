// Large voxel arrays and tables backed by huge pages where the system offers them, and faulted in by several threads.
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

// Arrays at least this large are faulted in by several threads at once; below it one thread is as quick.
constexpr std::size_t kMinParallelFaultBytes = std::size_t{64} << 20;
// Each thread faults in at least this much.
constexpr std::size_t kParallelFaultBytesPerThread = std::size_t{32} << 20;

// Has the kernel fault in (and zero) every page of [data, data + bytes), split among up to `threads` threads (0: one
// per hardware thread), before the memory is first written: a new table's first write would otherwise fault its
// pages in one at a time on the one thread that zeroes it (on a virtual machine about as long as building a 512^3
// bag's tables takes), where the faults of several threads run side by side. Linux's MADV_POPULATE_WRITE; nothing
// happens below kMinParallelFaultBytes, on a kernel without it (before 5.14), or while setHugePageAdvice(false)
// holds (the benchmarks' run without either). The contents are never changed: the pages read as zeros, as new
// memory does. Call adviseHugePages first, so that the pages faulted in are huge ones.
void faultInMemory(void* data, std::size_t bytes, int threads = 0) noexcept;

// On by default; off, adviseHugePages and faultInMemory do nothing (benchmarks compare the two in one run).
void setHugePageAdvice(bool on) noexcept;
bool hugePageAdvice() noexcept;

}  // namespace unveil
