// Memory of the CPU's per-volume tables (cell maxima, clear-cell distances, normals) handed from a volume that is
// gone to the next one: a screening server takes one bag after another, mostly of one size, and a 512^3 bag's
// tables are 768 MiB that the kernel would otherwise fault in and zero again page by page (on a virtual machine
// about as long as building the tables takes).
#pragma once

#include <atomic>
#include <cstddef>
#include <mutex>
#include <new>
#include <vector>

#include "render/volume/huge_pages.h"

namespace unveil {

// At most this many bytes of tables are kept for the next volume; a table given back beyond it is freed.
constexpr std::size_t kMaxSpareTableBytes = std::size_t{1} << 30;
// Tables smaller than this are freed at once: taking them anew costs little.
constexpr std::size_t kMinSpareTableBytes = std::size_t{16} << 20;

namespace detail {
template <typename T>
struct SpareTables {
  std::mutex mutex;
  std::vector<std::vector<T>> tables;
};
// Never destroyed: volumes freed during the program's exit may still give their tables back.
template <typename T>
SpareTables<T>& spareTables() {
  static auto* spare = new SpareTables<T>();
  return *spare;
}
inline std::atomic<std::size_t>& spareTableBytes() {
  static std::atomic<std::size_t> bytes{0};
  return bytes;
}
}  // namespace detail

// `count` elements for a table that its builder writes every element of: a spare table's memory where one holds
// them (its old contents left in place), else zeroed memory of its own.
template <typename T>
std::vector<T> takeTableMemory(std::size_t count) {
  auto& spare = detail::spareTables<T>();
  std::vector<T> table;
  {
    std::lock_guard lock(spare.mutex);
    auto best = spare.tables.end();
    for (auto it = spare.tables.begin(); it != spare.tables.end(); ++it) {
      if (it->capacity() >= count && (best == spare.tables.end() || it->capacity() < best->capacity())) best = it;
    }
    if (best != spare.tables.end()) {
      table = std::move(*best);
      spare.tables.erase(best);
      detail::spareTableBytes() -= table.capacity() * sizeof(T);
    }
  }
  if (table.capacity() < count) {
    // New memory: advised, and faulted in by several threads, before resize zeroes every page of it on this one.
    table.reserve(count);
    adviseHugePages(table.data(), count * sizeof(T));
    faultInMemory(table.data(), count * sizeof(T));
  }
  table.resize(count);
  return table;
}

// Keeps `table`'s memory for takeTableMemory, within kMaxSpareTableBytes; otherwise `table` is left as it was.
template <typename T>
void giveBackTableMemory(std::vector<T>&& table) noexcept {
  const std::size_t bytes = table.capacity() * sizeof(T);
  if (bytes < kMinSpareTableBytes) return;
  auto& spare = detail::spareTables<T>();
  std::lock_guard lock(spare.mutex);
  if (detail::spareTableBytes() + bytes > kMaxSpareTableBytes) return;
  try {
    spare.tables.push_back(std::move(table));
    detail::spareTableBytes() += bytes;
  } catch (const std::bad_alloc&) {
    // No room to list it: it is freed with its owner.
  }
}

// The bytes of tables kept for the next volume.
inline std::size_t spareTableBytes() { return detail::spareTableBytes(); }

// Frees every kept table (tests; a caller that wants the memory back at once).
template <typename T>
void releaseSpareTables() {
  auto& spare = detail::spareTables<T>();
  std::lock_guard lock(spare.mutex);
  for (const auto& table : spare.tables) detail::spareTableBytes() -= table.capacity() * sizeof(T);
  spare.tables.clear();
}

}  // namespace unveil
