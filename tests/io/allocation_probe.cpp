// The replaced global allocation functions behind LargestAllocation: malloc and free, plus the bookkeeping.
#include "tests/io/allocation_probe.h"

#include <atomic>
#include <cstdlib>
#include <new>

namespace {

std::atomic<bool> gArmed{false};
std::atomic<std::size_t> gLargest{0};

void* allocate(std::size_t bytes) {
  if (gArmed.load(std::memory_order_relaxed)) {
    std::size_t seen = gLargest.load(std::memory_order_relaxed);
    while (bytes > seen && !gLargest.compare_exchange_weak(seen, bytes, std::memory_order_relaxed)) {
    }
  }
  void* p = std::malloc(bytes == 0 ? 1 : bytes);
  if (!p) throw std::bad_alloc();
  return p;
}

}  // namespace

namespace unveil::test {

LargestAllocation::LargestAllocation() {
  gLargest.store(0);
  gArmed.store(true);
}
LargestAllocation::~LargestAllocation() { gArmed.store(false); }
std::size_t LargestAllocation::bytes() const { return gLargest.load(); }

}  // namespace unveil::test

// Every non-aligned form, so that memory from any of them is released by the matching free.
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
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
