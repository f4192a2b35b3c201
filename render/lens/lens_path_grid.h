// The lens path search's grid on the host: where the grid lies and what its cells cost (the problem), the cost
// field solved on the CPU, and the cheapest cell path read back from a field that either backend solved.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "render/core/path_grid.h"
#include "render/core/vec_math.h"
#include "render/lens/lens_auto.h"
#include "render/volume/volume.h"

namespace unveil {

// Hostile or impossible path requests (a target far outside the volume, NaN positions); the message says which.
class LensPathError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct LensPathGridLimits {
  // Cells of one search: the grid takes the finest cell size (1, 2, 4 or 8 voxels) that keeps within this.
  static constexpr std::uint32_t kMaxCells = 1u << 19;
  static constexpr int kMaxCellVoxels = 8;
  // The grid spans the target and the point where the eye's line enters the volume, widened on every side by
  // this share of their distance, and by at least kMinMarginVoxels.
  static constexpr float kMarginFraction = 0.5f;
  static constexpr int kMinMarginVoxels = 12;
  // Cells this close to a wall (Chebyshev distance in cells) cost more, so that paths keep to the middle of a gap.
  static constexpr int kClearanceCells = 3;
  // Extra cost of a voxel's length per unit of optical depth per voxel: how far a path goes round faint material.
  static constexpr float kOpacityCostPerDepth = 24.f;
  static constexpr float kTargetCostFactor = 4.f;  // cells of the target itself: the path's last steps only
};

// A cell where a path may start, and the cost of the leg from the eye to its centre (outside the volume).
struct PathSeed {
  std::uint32_t cell = 0;
  std::uint32_t cost = 0;
};

// Everything either backend needs to solve the grid, in host memory. Built by makeLensPathGridProblem.
struct LensPathGridProblem {
  PathGrid grid;
  float rawScale = 1.f;   // normalised = raw * rawScale + rawOffset
  float rawOffset = 0.f;
  int lutSize = 0;
  std::vector<std::uint8_t> levelTable;      // kPathLevelTableRows rows of lutSize levels
  std::array<std::uint16_t, 256> levelMultiplier{};  // by level (kPathLevelWall: 0)
  std::array<std::uint16_t, LensPathGridLimits::kClearanceCells + 1> clearanceMultiplier{};  // [0]: far from walls
  std::array<std::uint32_t, kPathMoves> moveLength{};  // cost units, rounded up
  std::array<double, 256> levelOpticalDepth{};         // per voxel of length: an upper bound, for the host's legs
  std::vector<std::uint32_t> targetCells;              // sorted cell indices that belong to the lens's target
  std::vector<PathSeed> seeds;                          // sorted by cell
  std::uint32_t goalCell = 0;                           // holds the target point
  Vec3f spacingMm;
  float voxelMm = 1.f;                                  // the smallest spacing

  PathClassifier classifier() const { return PathClassifier{rawScale, rawOffset, lutSize, levelTable.data()}; }
  std::uint32_t cellCount() const {
    return static_cast<std::uint32_t>(grid.cells.x) * static_cast<std::uint32_t>(grid.cells.y) *
           static_cast<std::uint32_t>(grid.cells.z);
  }
};

// The grid for a path from the eye to `targetMm` under the baked transfer function `lut`, with the lens's target
// region (growTargetRegion) passable. Throws LensPathError for positions that are not finite.
LensPathGridProblem makeLensPathGridProblem(const Volume& volume, const std::vector<Vec4f>& lut,
                                            const TargetRegion& region, Vec3f eyeMm, Vec3f targetMm);

// A solved grid: per cell its level, multiplier and the cost of the cheapest path from the eye. Exact (equal on
// every backend) for every cell a cheapest path to the goal may use; elsewhere an upper bound or kPathUnreached.
struct LensPathGridField {
  std::vector<std::uint8_t> levels;
  std::vector<std::uint16_t> multipliers;
  std::vector<std::uint32_t> costs;
  std::uint32_t goalCost = kPathUnreached;
  std::uint64_t work = 0;  // cells settled (CPU) or relaxation rounds (GPU), for the benchmarks
};

// Best-first search from the seeds to the goal on the host.
LensPathGridField solveLensPathGridCpu(const Volume& volume, const LensPathGridProblem& problem);

// The cells' levels and multipliers alone (what both backends compute before the costs), for tests.
void classifyLensPathGridCpu(const Volume& volume, const LensPathGridProblem& problem, LensPathGridField& field);

// The cells of the cheapest path, from a seed to the goal; empty when the goal is unreached. Among equally cheap
// predecessors the first move in move order wins, so equal fields give equal paths.
std::vector<std::uint32_t> tracePathCells(const LensPathGridProblem& problem, const LensPathGridField& field);

// Geometry of the grid in world millimetres.
Vec3f pathCellCenterMm(const LensPathGridProblem& problem, std::uint32_t cell);
// The cell holding a world point, or false outside the grid.
bool pathCellAtMm(const LensPathGridProblem& problem, Vec3f pointMm, std::uint32_t& cell);

// A straight leg judged on the solved grid: its cost (in cost units, walls excluded) and an upper bound of the
// optical depth of its material (the target's cells count as clear). Parts outside the volume are clear; parts
// inside the volume but outside the grid are unknown, and block.
struct GridLeg {
  bool open = false;
  double cost = 0.0;
  double opticalDepth = 0.0;
};
GridLeg gridLeg(const LensPathGridProblem& problem, const LensPathGridField& field, Vec3f fromMm, Vec3f toMm);

}  // namespace unveil
