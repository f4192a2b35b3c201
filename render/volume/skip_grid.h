// Empty-space skipping: per-brick value ranges of a volume, classified against a transfer function.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "render/core/ray_march.h"
#include "render/volume/recent_values.h"
#include "render/volume/volume.h"

namespace unveil {

// A skip table depends on the transfer function only through which of its table entries have opacity.
using VisibleEntries = std::vector<bool>;
// Skip tables kept per volume: a session's frames share one while its transfer function keeps its visible entries.
constexpr std::size_t kSkipTableCacheSize = 4;

// Normalised min/max per brick, over the brick and the voxels that trilinear and gradient reads from inside it
// can touch (two voxels beyond each face). Computed once per volume and not changed after; copies share
// `skipTables`, the tables skipTable built from these ranges.
struct BrickRanges {
  static constexpr int kDefaultBrickVoxels = 8;
  int brickVoxels = kDefaultBrickVoxels;
  Vec3i bricks;
  std::vector<float> minValue;
  std::vector<float> maxValue;
  std::shared_ptr<RecentValues<VisibleEntries, std::vector<std::uint8_t>>> skipTables =
      std::make_shared<RecentValues<VisibleEntries, std::vector<std::uint8_t>>>(kSkipTableCacheSize);
};

// The table builders below split their pass among `threads` threads (0: one per hardware thread); the tables do not
// depend on how many.
BrickRanges computeBrickRanges(const Volume& volume, int brickVoxels = BrickRanges::kDefaultBrickVoxels,
                               int threads = 0);

// One flag per brick: can any sample there be visible under this baked transfer function?
std::vector<std::uint8_t> classifyBricks(const BrickRanges& ranges, const std::vector<Vec4f>& lut);

// The empty radius of every brick from its flags (SkipGridView): 0 for an occupied brick, else the Chebyshev
// distance in bricks to the nearest occupied one (bricks outside the grid do not count), at most kMaxEmptyRadius.
constexpr int kMaxEmptyRadius = 255;
std::vector<std::uint8_t> emptyRadii(const std::vector<std::uint8_t>& occupied, Vec3i bricks);

// What SkipGridView::occupied points to: the flags followed by the empty radii. Built once per pattern of visible
// entries (BrickRanges::skipTables), not per frame: a 512^3 volume's table takes about 18 ms.
std::shared_ptr<const std::vector<std::uint8_t>> skipTable(const BrickRanges& ranges, const std::vector<Vec4f>& lut);

// The finest level of skipping, for the CPU. Per trilinear cell (the eight voxels from (x, y, z) to
// (x + 1, y + 1, z + 1), clamped at the far faces): an upper bound of its normalised values on a scale of
// kCellLevels. Indexed like the voxels, so that a sample's cell index is its voxel index. Computed once per
// volume (one byte per voxel): a transfer function enters only through clearCellLevel(visibleFrom), one of 257
// values that stays the same while colours and opacities above the first visible value are edited.
constexpr int kCellLevels = 255;
struct CellMaxima {
  Vec3i dims;
  std::vector<std::uint8_t> levels;
};

CellMaxima computeCellMaxima(const Volume& volume, int threads = 0);

// The level below which a cell holds only values under visibleFrom (0: no cell is clear).
int clearCellLevel(float visibleFrom);

// Per cell, the Chebyshev distance in cells to the nearest cell at or above clearLevel (0 for such a cell; cells
// outside the grid do not count), at most kMaxClearDistance: every sample less than that distance (minus one
// cell) away in each axis is clear (SkipGridView::cellDistance).
constexpr int kMaxClearDistance = 255;
std::vector<std::uint8_t> clearCellDistances(const CellMaxima& cells, int clearLevel, int threads = 0);

}  // namespace unveil
