// The lens path search's grid on the host: where the grid lies and what its cells cost (the problem), the cost
// field solved on the CPU, and the cheapest cell path read back from a field that either backend solved.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <vector>

#include "render/core/path_grid.h"
#include "render/core/vec_math.h"
#include "render/lens/lens_auto.h"
#include "render/volume/skip_grid.h"
#include "render/volume/volume.h"

namespace unveil {

// Hostile or impossible path requests (a target far outside the volume, NaN positions); the message says which.
class LensPathError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct LensPathGridLimits {
  // Cells of one search: the grid takes the finest cell size (1, 2, 4 or 8 voxels) that keeps within this.
  static constexpr std::uint32_t kMaxCells = 1u << 18;
  static constexpr int kMaxCellVoxels = 8;
  // The grid spans the target and the point where the eye's line enters the volume, widened on every side by
  // this share of their distance, and by at least kMinMarginVoxels.
  static constexpr float kMarginFraction = 0.5f;
  static constexpr int kMinMarginVoxels = 12;
  // A search that finds nothing is tried once more on a grid this much wider (kMaxWiden at most).
  static constexpr float kRetryWiden = 2.f;
  static constexpr float kMaxWiden = 8.f;
  // Cells this close to a wall (Chebyshev distance in cells) cost more, so that paths keep to the middle of a gap.
  static constexpr int kClearanceCells = 3;
  // Extra cost of a voxel's length per unit of optical depth per voxel: how far a path goes round faint material.
  static constexpr float kOpacityCostPerDepth = 24.f;
  static constexpr float kTargetCostFactor = 4.f;  // cells of the target itself: the path's last steps only
  // Seeds: at most this many cells of a layer across the axis are tried (evenly spread), each by a line traced
  // to the eye; a seed's line may gather at most kMaxSeedOpacity.
  static constexpr int kMaxSeedLines = 1024;
  static constexpr float kMaxSeedOpacity = 0.5f;
  // The seeds' layer lies this far before the first wall on the axis (times the widening).
  static constexpr float kSeedMarginVoxels = 4.f;
};

// What the host knows of the volume under one transfer function, for tracing straight lines through it: the
// baked table, the lens's target region (left out of every trace) and, when given, which bricks are empty.
struct LensPathProbe {
  const Volume* volume = nullptr;
  std::vector<Vec4f> lut;
  TargetRegion region;
  // Per brick, nonzero where a sample may have opacity: the brick's value range widened by one table entry each
  // way (so that rounding of the range never hides one). Null: nothing is skipped.
  std::shared_ptr<const std::vector<std::uint8_t>> occupied;
  Vec3i bricks;
  int brickVoxels = 8;
};
// `ownWithin` bounds the target's region (LensSettings::targetBoundsMm).
// `regions` (may be null): the volume's cache of grown regions (growTargetRegion).
LensPathProbe makeLensPathProbe(const Volume& volume, const BrickRanges* ranges, const std::vector<Vec4f>& lut,
                                Vec3f targetMm, Vec3f axis, const std::optional<BoxMm>& ownWithin = std::nullopt,
                                TargetRegionCache* regions = nullptr);

// What a straight segment crosses, sampled every kTraceStepVoxels as the renderer samples, the target's region
// left out and empty bricks skipped.
struct SegmentTrace {
  bool wall = false;        // a sample at or above kPathWallOpacity
  float wallAtMm = 0.f;     // distance from the start to the first such sample
  float opacity = 0.f;      // gathered front to back (onto `gathered` passed in)
  double opticalDepth = 0.0;  // sum of -ln(1 - opacity per sample)
};
constexpr float kTraceStepVoxels = 0.5f;
// Stops at the first wall sample when stopAtWall, and once the gathered opacity exceeds stopAbove.
SegmentTrace traceSegment(const LensPathProbe& probe, Vec3f fromMm, Vec3f toMm, float gathered = 0.f,
                          bool stopAtWall = false, float stopAbove = 1.f);

// A cell where a path may start, and the cost of the leg from the eye to its centre.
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
  // For the host only, and only for integer voxels (no NaN to hide): the probe's brick flags, so that cells in
  // bricks where no sample has opacity are known clear without reading their voxels. Null: read them all.
  std::shared_ptr<const std::vector<std::uint8_t>> occupiedBricks;
  Vec3i bricks;
  int brickVoxels = 8;

  PathClassifier classifier() const { return PathClassifier{rawScale, rawOffset, lutSize, levelTable.data()}; }
  std::uint32_t cellCount() const {
    return static_cast<std::uint32_t>(grid.cells.x) * static_cast<std::uint32_t>(grid.cells.y) *
           static_cast<std::uint32_t>(grid.cells.z);
  }
};

// The grid for a path from the eye to `targetMm`, the probe's target region passable. It spans the target and
// the axis back to a margin before the first wall the axis meets (to where it enters the volume when it meets
// none), widened by the margin on every side (the margin: kMarginFraction of the depth from that wall to the
// target, at least kMinMarginVoxels); its seeds are cells of the layer across the axis kSeedMarginVoxels before
// that wall that the eye sees. `widen` scales the margins (a search that finds nothing tries again wider).
// Throws LensPathError for positions that are not finite.
LensPathGridProblem makeLensPathGridProblem(const LensPathProbe& probe, Vec3f eyeMm, Vec3f targetMm, float widen = 1.f);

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

// A straight leg judged on the solved grid where it crosses the grid (an upper bound of its material, the
// target's cells counted as clear) and by the probe's samples elsewhere: its cost in cost units and optical depth.
struct GridLeg {
  bool open = false;
  double cost = 0.0;
  double opticalDepth = 0.0;
};
GridLeg gridLeg(const LensPathProbe& probe, const LensPathGridProblem& problem, const LensPathGridField& field,
                Vec3f fromMm, Vec3f toMm);

}  // namespace unveil
