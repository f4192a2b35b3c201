// The lens's automatic path: where its axis passed the occluders when it opened (the gap memory), the centre
// line chosen whenever the camera, the target or the transfer function changes, and the fade between two paths.
// docs/lens.md ("The automatic path") describes the method and its costs.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "render/core/vec_math.h"
#include "render/lens/lens_auto.h"
#include "render/lens/lens_path_grid.h"
#include "render/view/transfer_function_points.h"
#include "render/volume/loaded_volume.h"
#include "render/volume/volume.h"

namespace unveil {

enum class LensPathKind {
  kStraight,    // the straight axis from the eye is free
  kThroughGap,  // eye -> the gap kept at opening -> target
  kSearched,    // a path found by the search over the volume's coarse occupancy
  kUser,        // the user's own lens.path
  kNoFreePath,  // nothing free was found; the last free path is kept
};
const char* lensPathKindName(LensPathKind kind);

struct LensPathLimits {
  // A centre line is free while the opacity it gathers before the target stays below the pick threshold: a pick
  // along it would still land on the target.
  static constexpr float kMaxFreeOpacity = 0.5f;
  static constexpr int kMaxAutoWaypoints = 4;          // of kMaxLensWaypoints
  static constexpr float kBendPenaltyVoxels = 12.f;    // each waypoint costs as much as this much more length
  static constexpr int kMaxCandidateVertices = 48;     // of the grid path, where waypoints may go
  static constexpr int kSmoothingRounds = 4;
  // How far a waypoint tries to move towards the line between its neighbours, in turn, in one round.
  static constexpr float kSmoothingShares[3] = {1.f, 0.5f, 0.25f};
  static constexpr float kStraightBendDegrees = 1.f;  // smoothed bends below this are dropped
  static constexpr float kSampleStepVoxels = 0.5f;     // samples along a centre line when checking it
  // Gap memory: the free cross-section is probed in this many directions out to this radius, once per voxel of
  // axis; the axis is narrowed where the cross-section's radius falls below kGapNarrowFraction of the probe's.
  static constexpr int kGapProbeDirections = 16;
  static constexpr float kGapProbeRadiusVoxels = 12.f;
  static constexpr float kGapNarrowFraction = 0.75f;
  // A kept gap serves only the target it was found for.
  static constexpr float kGapTargetToleranceVoxels = 1.5f;
  // How long a session fades from one path to the next (blendLensPaths).
  static constexpr float kFadeSeconds = 0.3f;
};

// Where the lens's axis passed through the occluders in front of its target when the lens opened. Plain data:
// the session keeps it with the lens and passes it to chooseLensPath.
struct LensGap {
  bool found = false;        // the axis passes a narrowing of free space in front of the target
  bool axisBlocked = false;  // the axis itself meets a wall before the target (an explicit target behind one)
  Vec3f targetMm;
  Vec3f axis;                // unit, from the eye to the target at opening
  Vec3f narrowestMm;         // the axis point where the free cross-section is smallest
  float narrowestRadiusMm = 0.f;  // radius of a disk of that cross-section's area
  Vec3f mouthMm;             // eye-side end of the passage: the last axis point before free space narrows
};

// The gap memory of a lens opened on `targetMm` seen from `eyeMm` (the target's region bounded by `ownWithin`,
// LensSettings::targetBoundsMm). Throws LensPathError for hostile positions.
LensGap findLensGap(const Volume& volume, const TransferFunction& transferFunction, Vec3f eyeMm, Vec3f targetMm,
                    const std::optional<BoxMm>& ownWithin = std::nullopt, TargetRegionCache* regions = nullptr);
LensGap findLensGap(const LoadedVolume& volume, const TransferFunction& transferFunction, Vec3f eyeMm, Vec3f targetMm,
                    const std::optional<BoxMm>& ownWithin = std::nullopt);

struct LensPathRequest {
  Vec3f eyeMm;
  Vec3f targetMm;
  std::optional<BoxMm> targetBoundsMm;  // LensSettings::targetBoundsMm
  LensGap gap;                      // findLensGap at opening; ignored when it belongs to another target
  std::vector<Vec3f> userPath;      // the user's lens.path: wins when not empty
  std::vector<Vec3f> lastFreePath;  // waypoints of the last free choice, kept when nothing is free now
  // False: when neither the straight axis nor the kept gap is free, the search is not run; the answer is then
  // kNoFreePath with lastFreePath and searchDeferred set (a session searches at most every so often).
  bool allowSearch = true;
};

struct LensPathSearchStats {
  bool ran = false;
  int cellVoxels = 0;
  std::uint32_t cells = 0;
  std::uint64_t work = 0;   // LensPathGridField::work
  double gridMs = 0.0;      // building and solving the grid
  double totalMs = 0.0;     // the whole search, waypoints and smoothing included
};

struct LensPath {
  LensPathKind kind = LensPathKind::kStraight;
  std::vector<Vec3f> waypoints;  // for LensSettings::path; empty for the straight axis
  float opacity = 0.f;           // gathered before the target along the centre line
  LensPathSearchStats search;
  bool searchDeferred = false;   // a search was needed but not allowed (LensPathRequest::allowSearch)
};

// Solves a grid problem where the volume is resident: solveLensPathGridCpu, or a backend's own
// (RenderBackend::solveLensPathGrid; the CUDA backend solves on the card).
using LensPathGridSolver = std::function<LensPathGridField(const LensPathGridProblem&)>;
LensPathGridSolver cpuLensPathGridSolver(const Volume& volume);

// The centre line for the lens now: the user's path; else the straight axis while it is free; else eye -> kept
// gap -> target; else a searched path; else kNoFreePath with request.lastFreePath. `ranges` (may be null) lets
// the line traces skip empty bricks. Throws LensPathError for hostile positions (not finite, the target outside
// the volume, the eye on the target). An empty solver means the CPU's.
LensPath chooseLensPath(const Volume& volume, const BrickRanges* ranges, const TransferFunction& transferFunction,
                        const LensPathRequest& request, const LensPathGridSolver& solver = {},
                        TargetRegionCache* regions = nullptr);  // regions: the volume's cache (growTargetRegion)
// With the volume's brick ranges.
LensPath chooseLensPath(const LoadedVolume& volume, const TransferFunction& transferFunction,
                        const LensPathRequest& request, const LensPathGridSolver& solver = {});

// The search alone: grid, cheapest cell path, waypoints by a shortest path with a bend penalty over the cell
// path's vertices, smoothing. kSearched, or kNoFreePath with no waypoints.
LensPath searchLensPath(const LensPathProbe& probe, Vec3f eyeMm, Vec3f targetMm, const LensPathGridSolver& solver);

// Opacity gathered along eye -> waypoints -> target, from where it enters the volume until the target, the
// target's own region left out, sampled as the renderer samples.
float centreLineOpacity(const LensPathProbe& probe, Vec3f eyeMm, const std::vector<Vec3f>& waypoints, Vec3f targetMm);

// The waypoints in between two paths, at t in [0, 1] (eased here; t <= 0 gives `from`, t >= 1 `to`). Both paths are
// read as polylines eye -> waypoints -> target and sampled at the union of their corners' positions (as shares of
// their lengths), so either shows unchanged at its end of the fade, and the samples are blended pair by pair.
// At most kMaxLensWaypoints points; a union larger than that keeps `to`'s corners and the best spread of `from`'s.
std::vector<Vec3f> blendLensPaths(Vec3f eyeMm, Vec3f targetMm, const std::vector<Vec3f>& from,
                                  const std::vector<Vec3f>& to, float t);

// A fade between two paths, as a session keeps it.
struct LensPathFade {
  std::vector<Vec3f> from;
  std::vector<Vec3f> to;
  float progress = 1.f;  // advance by frame time / LensPathLimits::kFadeSeconds

  std::vector<Vec3f> shown(Vec3f eyeMm, Vec3f targetMm) const { return blendLensPaths(eyeMm, targetMm, from, to, progress); }
  // Fades from what shows now (mid-fade too) to `next`; nothing changes when `next` is already the goal.
  void retarget(Vec3f eyeMm, Vec3f targetMm, const std::vector<Vec3f>& next);
};

}  // namespace unveil
