// A volume with what every backend derives from it once: brick ranges, and the CPU's tables on first use.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "render/volume/normal_volume.h"
#include "render/volume/recent_values.h"
#include "render/volume/skip_grid.h"
#include "render/volume/table_memory.h"
#include "render/volume/volume.h"

namespace unveil {

// A number no other LoadedVolume of this process has had, from 1.
inline std::uint64_t nextLoadedVolumeSerial() {
  static std::atomic<std::uint64_t> next{1};
  return next.fetch_add(1, std::memory_order_relaxed);
}

// A volume with what every backend derives from it once. Immutable once built; shared between sessions.
struct LoadedVolume {
  LoadedVolume(std::string volumeId, Volume v) : id(std::move(volumeId)), volume(std::move(v)) {
    ranges = computeBrickRanges(volume);
  }
  // The CPU's tables' memory goes to the next volume's (render/volume/table_memory.h).
  ~LoadedVolume() {
    giveBackTableMemory(std::move(cells_.levels));
    giveBackTableMemory(std::move(normals_));
  }
  LoadedVolume(const LoadedVolume&) = delete;
  LoadedVolume& operator=(const LoadedVolume&) = delete;
  std::string id;
  Volume volume;
  BrickRanges ranges;
  // Tells this volume from every other of the process, also from one built later at the same address (which
  // the heap or the stack reuses): what caches of derived data, such as a device's resident copies, key on.
  const std::uint64_t serial = nextLoadedVolumeSerial();

  // The CPU's tables, built on first use (only where the CPU renders the volume) and thread-safe.
  // Cell maxima: one byte per voxel.
  const CellMaxima& cellMaxima() const {
    std::call_once(cellsOnce_, [this] { cells_ = computeCellMaxima(volume); });
    return cells_;
  }
  // Clear-cell distances for one clearCellLevel: one byte per voxel each, the last kClearDistanceCacheSize
  // levels kept (a transfer-function edit that keeps the first visible value keeps its level).
  static constexpr std::size_t kClearDistanceCacheSize = 3;
  std::shared_ptr<const std::vector<std::uint8_t>> clearDistances(int clearLevel) const {
    const CellMaxima& cells = cellMaxima();
    const auto table = distances_.get(clearLevel, [&] { return SpareOnRelease{clearCellDistances(cells, clearLevel)}; });
    return {table, &table->bytes};
  }
  // Unit normals, where the CPU shades with precomputed normals: four bytes per voxel.
  const std::vector<PackedNormal>& unitNormals() const {
    std::call_once(normalsOnce_, [this] {
      normals_ = computeUnitNormals(volume);
      normalsBuilt_.store(true, std::memory_order_release);
    });
    return normals_;
  }
  // Whether those tables are built already (a first frame would not wait for them).
  bool unitNormalsBuilt() const { return normalsBuilt_.load(std::memory_order_acquire); }
  bool clearDistancesBuilt(int clearLevel) const { return distances_.contains(clearLevel); }

 private:
  // A distance table whose memory goes to the next table once no frame holds it.
  struct SpareOnRelease {
    std::vector<std::uint8_t> bytes;
    SpareOnRelease(std::vector<std::uint8_t> table) : bytes(std::move(table)) {}
    SpareOnRelease(const SpareOnRelease&) = delete;
    SpareOnRelease& operator=(const SpareOnRelease&) = delete;
    SpareOnRelease(SpareOnRelease&&) = default;
    ~SpareOnRelease() { giveBackTableMemory(std::move(bytes)); }
  };
  mutable std::once_flag cellsOnce_;
  mutable CellMaxima cells_;
  mutable RecentValues<int, SpareOnRelease> distances_{kClearDistanceCacheSize};
  mutable std::once_flag normalsOnce_;
  mutable std::vector<PackedNormal> normals_;
  mutable std::atomic<bool> normalsBuilt_{false};
};

}  // namespace unveil
