// The lens path search's grid, written once for the CPU and the GPU: cells, their classes, moves and move costs.
// Costs are integers so that every correct shortest-path algorithm (a best-first search on the host, rounds of
// relaxation on the card) reaches the same numbers, and so the same path.
#pragma once

#include <cstdint>

#include "render/core/vec_math.h"

namespace unveil {

// A grid cell stands for cellVoxels^3 trilinear cells: the points of the volume whose eight interpolated voxels
// all lie in the window [firstVoxel + cellVoxels * i, firstVoxel + cellVoxels * (i + 1)] per axis (cellVoxels + 1
// voxels, clamped to the volume as the sampler clamps). Its centre, in voxel coordinates (voxel centres at
// k + 0.5), is firstVoxel + cellVoxels * (i + 0.5) + 0.5.
struct PathGrid {
  Vec3i firstVoxel;
  Vec3i cells;
  int cellVoxels = 1;
  Vec3i volumeDims;
};

// Opacity levels of a cell: 0 = no opacity anywhere in it, 1..kPathOpacityLevels - 1 = an upper bound of the
// opacity per voxel below kPathWallOpacity, then the two classes that are not opacity levels.
constexpr int kPathOpacityLevels = 64;
constexpr std::uint8_t kPathLevelTarget = 254;  // part of the lens's target: passable, at a price
constexpr std::uint8_t kPathLevelWall = 255;    // opacity per voxel at or above kPathWallOpacity: never entered
// Opacity per voxel (the smallest spacing) from which material blocks a path outright.
constexpr float kPathWallOpacity = 0.3f;

// Multipliers of move lengths: kPathMultiplierOne for clear space; 0 marks a wall.
constexpr int kPathMultiplierOne = 16;
constexpr std::uint16_t kPathWallMultiplier = 0;
// Cost units per voxel of length (of the smallest spacing) in clear space.
constexpr int kPathCostPerVoxel = 64;
constexpr std::uint32_t kPathUnreached = 0xffffffffu;

// The 26 moves to the neighbours of a cell; move m is offset (m' % 3 - 1, m' / 3 % 3 - 1, m' / 9 - 1) with m'
// skipping the centre (13).
constexpr int kPathMoves = 26;

UNVEIL_HD Vec3i pathMoveOffset(int move) {
  const int m = move < 13 ? move : move + 1;
  return Vec3i{m % 3 - 1, (m / 3) % 3 - 1, m / 9 - 1};
}

// Highest and lowest entries of a range-maximum table over kPathLevelTableSize opacity levels (one per entry of
// the baked transfer function): row k holds the maximum of 2^k consecutive entries.
constexpr int kPathLevelTableRows = 11;  // 2^10 = kTransferFunctionLutSize entries

// floor(log2(v)) for v >= 1.
UNVEIL_HD int floorLog2(unsigned v) {
#if defined(__CUDA_ARCH__)
  return 31 - __clz(v);
#else
  return 31 - __builtin_clz(v);
#endif
}

// The largest level among entries [i0, i1] (i0 <= i1 < size) of a range-maximum table of `size` entries per row.
UNVEIL_HD std::uint8_t rangeMaxLevel(const std::uint8_t* table, int size, int i0, int i1) {
  const int k = floorLog2(static_cast<unsigned>(i1 - i0 + 1));
  const std::uint8_t a = table[k * size + i0];
  const std::uint8_t b = table[k * size + i1 - (1 << k) + 1];
  return a > b ? a : b;
}

// raw * scale + offset rounded once per operation: the host build of this file's users turns off contraction
// into fused multiply-adds (CMake sets -ffp-contract=off), the device uses the rounding intrinsics, so both
// backends classify a voxel value the same way.
UNVEIL_HD float normalizedExactly(float raw, float scale, float offset) {
#if defined(__CUDA_ARCH__)
  return __fadd_rn(__fmul_rn(raw, scale), offset);
#else
  const float product = raw * scale;
  return product + offset;
#endif
}

// What classifies a cell from the raw values of its window.
struct PathClassifier {
  float scale = 1.f;   // normalised = raw * scale + offset, scale > 0
  float offset = 0.f;
  int lutSize = 0;     // entries of the baked transfer function
  const std::uint8_t* levelTable = nullptr;  // kPathLevelTableRows rows of lutSize levels
};

// The cell's level from the smallest and largest raw value in its window (NaN anywhere: pass -inf and +inf).
// lookupTransferFunction interpolates entries floor(x) and floor(x) + 1 at x = value * (size - 1), so the
// entries from floor(min x) to ceil(max x) bound the opacity of every sample in the cell.
UNVEIL_HD std::uint8_t classifyPathCell(const PathClassifier& c, float rawMin, float rawMax) {
  const float n = static_cast<float>(c.lutSize - 1);
  const float lo = clampf(normalizedExactly(rawMin, c.scale, c.offset), 0.f, 1.f) * n;
  const float hi = clampf(normalizedExactly(rawMax, c.scale, c.offset), 0.f, 1.f) * n;
  // Both are in [0, n]: truncation is the floor, and one more where it cut something off the ceiling.
  int i0 = static_cast<int>(lo);
  int i1 = static_cast<int>(hi);
  if (static_cast<float>(i1) < hi) ++i1;
  i0 = i0 < 0 ? 0 : (i0 > c.lutSize - 1 ? c.lutSize - 1 : i0);
  i1 = i1 < i0 ? i0 : (i1 > c.lutSize - 1 ? c.lutSize - 1 : i1);
  return rangeMaxLevel(c.levelTable, c.lutSize, i0, i1);
}

UNVEIL_HD bool pathCellInside(const PathGrid& g, int x, int y, int z) {
  return x >= 0 && y >= 0 && z >= 0 && x < g.cells.x && y < g.cells.y && z < g.cells.z;
}

UNVEIL_HD std::uint32_t pathCellIndex(const PathGrid& g, int x, int y, int z) {
  return (static_cast<std::uint32_t>(z) * static_cast<std::uint32_t>(g.cells.y) + static_cast<std::uint32_t>(y)) *
             static_cast<std::uint32_t>(g.cells.x) +
         static_cast<std::uint32_t>(x);
}

UNVEIL_HD Vec3i pathCellOf(const PathGrid& g, std::uint32_t index) {
  const int x = static_cast<int>(index % static_cast<std::uint32_t>(g.cells.x));
  const std::uint32_t rest = index / static_cast<std::uint32_t>(g.cells.x);
  return Vec3i{x, static_cast<int>(rest % static_cast<std::uint32_t>(g.cells.y)),
               static_cast<int>(rest / static_cast<std::uint32_t>(g.cells.y))};
}

// A move from cell a by `offset` may be taken when no cell of the box the two cells span is a wall, so that a
// diagonal move never cuts the corner of a wall. `multiplierAt(x, y, z)` gives a cell's multiplier (0 outside).
template <class MultiplierAt>
UNVEIL_HD bool pathMoveClear(const MultiplierAt& multiplierAt, Vec3i a, Vec3i offset) {
  const int nx = offset.x != 0 ? 1 : 0, ny = offset.y != 0 ? 1 : 0, nz = offset.z != 0 ? 1 : 0;
  for (int sz = 0; sz <= nz; ++sz)
    for (int sy = 0; sy <= ny; ++sy)
      for (int sx = 0; sx <= nx; ++sx) {
        if (multiplierAt(a.x + sx * offset.x, a.y + sy * offset.y, a.z + sz * offset.z) == kPathWallMultiplier) {
          return false;
        }
      }
  return true;
}

// The cost of a move of `length` cost units into a cell with this multiplier (> 0): never below the length, so
// that a straight-line estimate stays a lower bound.
UNVEIL_HD std::uint32_t pathMoveCost(std::uint32_t length, std::uint16_t multiplier) {
  return static_cast<std::uint32_t>((static_cast<std::uint64_t>(length) * multiplier) / kPathMultiplierOne);
}

// Saturating addition: an unreached cell stays unreached.
UNVEIL_HD std::uint32_t pathCostAdd(std::uint32_t a, std::uint32_t b) {
  const std::uint32_t s = a + b;
  return s < a || s == kPathUnreached ? kPathUnreached - 1u : s;
}

}  // namespace unveil
