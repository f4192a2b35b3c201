// The replaced global allocation functions behind AllocationProbe: malloc and free with a small header that
// remembers each block's size and whether a probe saw it allocated, plus the bookkeeping.
#include "tests/io/allocation_probe.h"

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

namespace {

// Before each block: its size and the probe that saw it allocated (0: none). 16 bytes keep malloc's alignment.
struct alignas(16) Header {
  std::size_t bytes;
  std::uint64_t probe;
};

std::atomic<std::uint64_t> gProbe{0};  // the live probe's number, 0 when none
std::atomic<std::uint64_t> gNextProbe{1};
std::atomic<std::size_t> gLargest{0};
std::atomic<std::int64_t> gLive{0};

void* allocate(std::size_t bytes) {
  const std::uint64_t probe = gProbe.load(std::memory_order_relaxed);
  auto* header = static_cast<Header*>(std::malloc(sizeof(Header) + bytes));
  if (!header) throw std::bad_alloc();
  header->bytes = bytes;
  header->probe = probe;
  if (probe != 0) {
    std::size_t seen = gLargest.load(std::memory_order_relaxed);
    while (bytes > seen && !gLargest.compare_exchange_weak(seen, bytes, std::memory_order_relaxed)) {
    }
    gLive.fetch_add(static_cast<std::int64_t>(bytes), std::memory_order_relaxed);
  }
  return header + 1;
}

void release(void* p) noexcept {
  if (!p) return;
  Header* header = static_cast<Header*>(p) - 1;
  if (header->probe != 0 && header->probe == gProbe.load(std::memory_order_relaxed)) {
    gLive.fetch_sub(static_cast<std::int64_t>(header->bytes), std::memory_order_relaxed);
  }
  std::free(header);
}

}  // namespace

namespace unveil::test {

AllocationProbe::AllocationProbe() {
  gLargest.store(0);
  gLive.store(0);
  gProbe.store(gNextProbe.fetch_add(1));
}
AllocationProbe::~AllocationProbe() { gProbe.store(0); }
std::size_t AllocationProbe::largestBytes() const { return gLargest.load(); }
std::int64_t AllocationProbe::liveBytes() const { return gLive.load(); }

}  // namespace unveil::test

// Every non-aligned form (the aligned ones keep their own pairing).
void* operator new(std::size_t bytes) { return allocate(bytes); }
void* operator new[](std::size_t bytes) { return allocate(bytes); }
void* operator new(std::size_t bytes, const std::nothrow_t&) noexcept {
  try {
    return allocate(bytes);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t bytes, const std::nothrow_t&) noexcept {
  try {
    return allocate(bytes);
  } catch (...) {
    return nullptr;
  }
}
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, std::size_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t) noexcept { release(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { release(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { release(p); }
