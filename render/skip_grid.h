// Empty-space skipping: per-brick value ranges of a volume, classified against a transfer function.
#pragma once

#include <cstdint>
#include <vector>

#include "render/core/ray_march.h"
#include "render/volume.h"

namespace unveil {

// Normalised min/max per brick, over the brick and the voxels that trilinear and gradient reads from inside it
// can touch (two voxels beyond each face). Computed once per volume.
struct BrickRanges {
  static constexpr int kDefaultBrickVoxels = 8;
  int brickVoxels = kDefaultBrickVoxels;
  Vec3i bricks;
  std::vector<float> minValue;
  std::vector<float> maxValue;
};

BrickRanges computeBrickRanges(const Volume& volume, int brickVoxels = BrickRanges::kDefaultBrickVoxels);

// One flag per brick: can any sample there be visible under this baked transfer function?
std::vector<std::uint8_t> classifyBricks(const BrickRanges& ranges, const std::vector<Vec4f>& lut);

// The empty radius of every brick from its flags (SkipGridView): 0 for an occupied brick, else the Chebyshev
// distance in bricks to the nearest occupied one (bricks outside the grid do not count), at most kMaxEmptyRadius.
constexpr int kMaxEmptyRadius = 255;
std::vector<std::uint8_t> emptyRadii(const std::vector<std::uint8_t>& occupied, Vec3i bricks);

// What SkipGridView::occupied points to: the flags followed by the empty radii.
std::vector<std::uint8_t> skipTable(const BrickRanges& ranges, const std::vector<Vec4f>& lut);

}  // namespace unveil
