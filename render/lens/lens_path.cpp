// The lens's automatic path: the gap memory, the choice of centre line, the searched path's waypoints and
// smoothing, and the blend between two paths.
#include "render/lens/lens_path.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "render/core/lens.h"
#include "render/core/transfer_function.h"
#include "render/volume/host_sampler.h"

namespace unveil {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

bool finite(Vec3f v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

bool insideBox(Vec3f p, Vec3f extent) {
  return p.x >= 0.f && p.y >= 0.f && p.z >= 0.f && p.x < extent.x && p.y < extent.y && p.z < extent.z;
}

bool inRegion(const TargetRegion& region, const Volume& volume, Vec3f pMm) {
  if (region.empty) return false;
  const Vec3f v = pMm / volume.spacingMm();
  return regionContainsVoxel(region, floorToInt(v.x), floorToInt(v.y), floorToInt(v.z));
}

float opacityOf(const std::vector<Vec4f>& lut, float value) {
  const TransferFunctionView view{lut.data(), static_cast<int>(lut.size())};
  return lookupTransferFunction(view, value).w;
}

// Checks what every entry point shares: finite positions, a target in (or at) the volume, an eye apart from it.
void checkPositions(const Volume& volume, Vec3f eyeMm, Vec3f targetMm) {
  if (!finite(eyeMm) || !finite(targetMm)) throw LensPathError("lens path: the eye and the target must be finite");
  const float voxelMm = minComponent(volume.spacingMm());
  const Vec3f extent = volume.extentMm();
  const Vec3f slack{voxelMm, voxelMm, voxelMm};
  const Vec3f lo = targetMm + slack, hi = extent + slack - targetMm;
  if (lo.x < 0.f || lo.y < 0.f || lo.z < 0.f || hi.x < 0.f || hi.y < 0.f || hi.z < 0.f) {
    throw LensPathError("lens path: the target lies outside the volume");
  }
  if (!(length(targetMm - eyeMm) > voxelMm)) throw LensPathError("lens path: the eye sits on the target");
}

// Perpendicular unit vectors to a unit axis.
void perpendiculars(Vec3f axis, Vec3f& e1, Vec3f& e2) {
  const Vec3f helper = std::fabs(axis.z) < 0.9f ? Vec3f{0, 0, 1} : Vec3f{1, 0, 0};
  e1 = normalize(cross(axis, helper));
  e2 = cross(axis, e1);
}

bool gapServes(const LensGap& gap, Vec3f targetMm, float voxelMm) {
  return gap.found && finite(gap.mouthMm) && finite(gap.narrowestMm) &&
         length(gap.targetMm - targetMm) <= LensPathLimits::kGapTargetToleranceVoxels * voxelMm;
}

float angleBetweenDegrees(Vec3f a, Vec3f b) {
  const float c = dot(normalize(a), normalize(b));
  return degreesFromRadians(std::acos(std::clamp(c, -1.f, 1.f)));
}

}  // namespace

const char* lensPathKindName(LensPathKind kind) {
  switch (kind) {
    case LensPathKind::kStraight: return "straight";
    case LensPathKind::kThroughGap: return "through-gap";
    case LensPathKind::kSearched: return "searched";
    case LensPathKind::kUser: return "user";
    case LensPathKind::kNoFreePath: return "no-free-path";
  }
  return "unknown";
}

float centreLineOpacity(const LensPathProbe& probe, Vec3f eyeMm, const std::vector<Vec3f>& waypoints, Vec3f targetMm) {
  std::vector<Vec3f> points;
  points.reserve(waypoints.size() + 2);
  points.push_back(eyeMm);
  points.insert(points.end(), waypoints.begin(), waypoints.end());
  points.push_back(targetMm);
  for (const Vec3f& p : points)
    if (!finite(p)) throw LensPathError("lens path: a waypoint is not finite");
  float gathered = 0.f;
  for (std::size_t i = 0; i + 1 < points.size() && gathered < kMaxSampleOpacity; ++i) {
    gathered = traceSegment(probe, points[i], points[i + 1], gathered, false, kMaxSampleOpacity).opacity;
  }
  return gathered;
}

LensGap findLensGap(const Volume& volume, const TransferFunction& transferFunction, Vec3f eyeMm, Vec3f targetMm,
                    const std::optional<BoxMm>& ownWithin, TargetRegionCache* regions) {
  checkPositions(volume, eyeMm, targetMm);
  using L = LensPathLimits;
  LensGap gap;
  gap.targetMm = targetMm;
  gap.axis = normalize(targetMm - eyeMm);
  const std::vector<Vec4f> lut = bakeTransferFunction(transferFunction);
  const TargetRegion region = growTargetRegion(volume, lut, targetMm, gap.axis, ownWithin, regions);
  const float voxelMm = minComponent(volume.spacingMm());
  const Vec3f extent = volume.extentMm();
  const Vec3f toVoxel = Vec3f{1, 1, 1} / volume.spacingMm();
  const SlabHit hit = intersectBox(eyeMm, gap.axis, Vec3f{0, 0, 0}, extent);
  const float distance = length(targetMm - eyeMm);
  const float start = std::clamp(hit.tNear, 0.f, distance);
  Vec3f e1, e2;
  perpendiculars(gap.axis, e1, e2);
  Vec3f probe[L::kGapProbeDirections];
  for (int j = 0; j < L::kGapProbeDirections; ++j) {
    const float phi = 2.f * kPi * static_cast<float>(j) / L::kGapProbeDirections;
    probe[j] = e1 * std::cos(phi) + e2 * std::sin(phi);
  }
  const float probeStepMm = L::kSampleStepVoxels * voxelMm;
  const int probeSteps = static_cast<int>(L::kGapProbeRadiusVoxels / L::kSampleStepVoxels);
  const float probeRadiusMm = static_cast<float>(probeSteps) * probeStepMm;

  withHostSampler(volume, [&](const auto& sampler) {
    // A wall as the search sees one: material at or above kPathWallOpacity that is not the target.
    auto wall = [&](Vec3f p) {
      if (!insideBox(p, extent)) return false;
      if (opacityOf(lut, sampler.sample(p * toVoxel)) < kPathWallOpacity) return false;
      return !inRegion(region, volume, p);
    };
    const int axisSteps = static_cast<int>(std::ceil((distance - start) / voxelMm));
    float narrowest = std::numeric_limits<float>::infinity();
    int firstNarrow = -1;
    Vec3f previous = eyeMm + gap.axis * start;
    for (int k = 0; k < axisSteps; ++k) {
      const Vec3f p = eyeMm + gap.axis * (start + (static_cast<float>(k) + 0.5f) * voxelMm);
      if (inRegion(region, volume, p)) break;  // the target's front
      if (wall(p)) {
        gap.axisBlocked = true;
        return;
      }
      if (!insideBox(p, extent)) continue;
      double sumSquares = 0.0;
      for (const Vec3f& d : probe) {
        float free = probeRadiusMm;
        for (int s = 1; s <= probeSteps; ++s) {
          if (wall(p + d * (static_cast<float>(s) * probeStepMm))) {
            free = static_cast<float>(s - 1) * probeStepMm;
            break;
          }
        }
        sumSquares += double(free) * free;
      }
      const float radius = static_cast<float>(std::sqrt(sumSquares / L::kGapProbeDirections));
      if (radius < L::kGapNarrowFraction * probeRadiusMm) {
        if (firstNarrow < 0) {
          firstNarrow = k;
          gap.mouthMm = previous;
        }
        if (radius < narrowest) {
          narrowest = radius;
          gap.narrowestMm = p;
          gap.narrowestRadiusMm = radius;
        }
      }
      previous = p;
    }
    gap.found = firstNarrow >= 0;
  });
  return gap;
}

LensPathGridSolver cpuLensPathGridSolver(const Volume& volume) {
  return [&volume](const LensPathGridProblem& problem) { return solveLensPathGridCpu(volume, problem); };
}

namespace {

// One search on one grid (searchLensPath): kSearched, or kNoFreePath; stats add up over tries.
LensPath searchOnGrid(const LensPathProbe& probe, Vec3f eyeMm, Vec3f targetMm, const LensPathGridSolver& solver,
                      float widen, LensPathSearchStats& stats) {
  using L = LensPathLimits;
  const Clock::time_point start = Clock::now();
  LensPath result;
  result.kind = LensPathKind::kNoFreePath;
  result.opacity = 1.f;
  const LensPathGridProblem problem = makeLensPathGridProblem(probe, eyeMm, targetMm, widen);
  const LensPathGridField field = solver ? solver(problem) : solveLensPathGridCpu(*probe.volume, problem);
  if (field.levels.size() != problem.cellCount() || field.multipliers.size() != problem.cellCount() ||
      field.costs.size() != problem.cellCount()) {
    throw LensPathError("lens path: the grid solver returned a field of the wrong size");
  }
  stats.ran = true;
  stats.cellVoxels = problem.grid.cellVoxels;
  stats.cells += problem.cellCount();
  stats.work += field.work;
  stats.gridMs += msSince(start);
  const Clock::time_point afterGrid = Clock::now();
  auto finish = [&] { stats.totalMs += msSince(afterGrid); };
  const std::vector<std::uint32_t> cells = tracePathCells(problem, field);
  if (cells.size() < 2) {
    finish();
    return result;
  }

  // Candidate waypoints: the cell path's centres (the goal's cell aside, the target point ends the path), evenly
  // thinned to kMaxCandidateVertices with the first and the last kept.
  std::vector<Vec3f> vertices;
  const std::size_t span = cells.size() - 1;
  const std::size_t count = std::min<std::size_t>(span, L::kMaxCandidateVertices);
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t at = count == 1 ? 0 : i * (span - 1) / (count - 1);
    vertices.push_back(pathCellCenterMm(problem, cells[at]));
  }
  const int n = static_cast<int>(vertices.size());
  const double depthLimit = -std::log(1.0 - double(L::kMaxFreeOpacity));
  const double bend = L::kBendPenaltyVoxels * kPathCostPerVoxel;
  constexpr double kBlocked = std::numeric_limits<double>::infinity();
  auto legCost = [&](Vec3f a, Vec3f b) {
    const GridLeg leg = gridLeg(probe, problem, field, a, b);
    return leg.open && leg.opticalDepth <= depthLimit ? leg.cost : kBlocked;
  };
  // Leg costs between vertices, from the eye (index n) and to the target (index n + 1), computed on demand.
  std::vector<double> memo(static_cast<std::size_t>(n + 2) * (n + 2), -1.0);
  auto pointOf = [&](int i) { return i < n ? vertices[static_cast<std::size_t>(i)] : (i == n ? eyeMm : targetMm); };
  auto leg = [&](int i, int j) {
    double& m = memo[static_cast<std::size_t>(i) * (n + 2) + j];
    if (m < 0.0) m = legCost(pointOf(i), pointOf(j));
    return m;
  };
  // Shortest path with a bend penalty over the vertices, in their order along the cell path: best[k][j] is the
  // cheapest eye -> ... -> vertex j with j the k-th waypoint.
  const int maxWaypoints = L::kMaxAutoWaypoints;
  std::vector<double> best(static_cast<std::size_t>(maxWaypoints + 1) * n, kBlocked);
  std::vector<int> parent(best.size(), -1);
  auto at = [n](int k, int j) { return static_cast<std::size_t>(k) * n + j; };
  for (int j = 0; j < n; ++j) best[at(1, j)] = leg(n, j) + bend;
  for (int k = 2; k <= maxWaypoints; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < j; ++i) {
        if (best[at(k - 1, i)] == kBlocked) continue;
        const double c = best[at(k - 1, i)] + leg(i, j) + bend;
        if (c < best[at(k, j)]) {
          best[at(k, j)] = c;
          parent[at(k, j)] = i;
        }
      }
  double bestTotal = leg(n, n + 1);  // no waypoint: the straight axis, if the grid calls it free
  int bestK = 0, bestLast = -1;
  for (int k = 1; k <= maxWaypoints; ++k)
    for (int j = 0; j < n; ++j) {
      if (best[at(k, j)] == kBlocked) continue;
      const double total = best[at(k, j)] + leg(j, n + 1);
      if (total < bestTotal) {
        bestTotal = total;
        bestK = k;
        bestLast = j;
      }
    }
  if (bestTotal == kBlocked) {
    finish();
    return result;
  }
  std::vector<Vec3f> waypoints(static_cast<std::size_t>(bestK));
  for (int k = bestK, j = bestLast; k >= 1; j = parent[at(k, j)], --k) waypoints[static_cast<std::size_t>(k - 1)] = vertices[static_cast<std::size_t>(j)];

  // Smoothing: each waypoint moves towards the line between its neighbours as far as both its legs stay free,
  // then bends too small to matter are dropped.
  auto open = [&](Vec3f a, Vec3f b) { return legCost(a, b) != kBlocked; };
  for (int round = 0; round < L::kSmoothingRounds; ++round) {
    for (std::size_t i = 0; i < waypoints.size(); ++i) {
      const Vec3f prev = i == 0 ? eyeMm : waypoints[i - 1];
      const Vec3f next = i + 1 == waypoints.size() ? targetMm : waypoints[i + 1];
      const Vec3f along = next - prev;
      const float len2 = dot(along, along);
      if (!(len2 > 0.f)) continue;
      const float t = std::clamp(dot(waypoints[i] - prev, along) / len2, 0.f, 1.f);
      const Vec3f straight = prev + along * t;
      for (float share : L::kSmoothingShares) {
        const Vec3f moved = waypoints[i] + (straight - waypoints[i]) * share;
        if (open(prev, moved) && open(moved, next)) {
          waypoints[i] = moved;
          break;
        }
      }
    }
  }
  for (std::size_t i = 0; i < waypoints.size();) {
    const Vec3f prev = i == 0 ? eyeMm : waypoints[i - 1];
    const Vec3f next = i + 1 == waypoints.size() ? targetMm : waypoints[i + 1];
    if (angleBetweenDegrees(waypoints[i] - prev, next - waypoints[i]) < L::kStraightBendDegrees && open(prev, next)) {
      waypoints.erase(waypoints.begin() + static_cast<std::ptrdiff_t>(i));
    } else {
      ++i;
    }
  }
  // The grid bounds the opacity from above; the samples themselves decide.
  const float opacity = centreLineOpacity(probe, eyeMm, waypoints, targetMm);
  finish();
  if (opacity > L::kMaxFreeOpacity) return result;
  result.kind = LensPathKind::kSearched;
  result.waypoints = std::move(waypoints);
  result.opacity = opacity;
  return result;
}

}  // namespace

LensPath searchLensPath(const LensPathProbe& probe, Vec3f eyeMm, Vec3f targetMm, const LensPathGridSolver& solver) {
  LensPathSearchStats stats;
  LensPath result;
  for (float widen : {1.f, LensPathGridLimits::kRetryWiden}) {
    result = searchOnGrid(probe, eyeMm, targetMm, solver, widen, stats);
    if (result.kind == LensPathKind::kSearched) break;
  }
  stats.totalMs += stats.gridMs;
  result.search = stats;
  return result;
}

LensPath chooseLensPath(const Volume& volume, const BrickRanges* ranges, const TransferFunction& transferFunction,
                        const LensPathRequest& request, const LensPathGridSolver& solver,
                        TargetRegionCache* regions) {
  using L = LensPathLimits;
  checkPositions(volume, request.eyeMm, request.targetMm);
  if (request.userPath.size() > static_cast<std::size_t>(kMaxLensWaypoints)) {
    throw LensPathError("lens path: at most " + std::to_string(kMaxLensWaypoints) + " waypoints");
  }
  const float voxelMm = minComponent(volume.spacingMm());
  const bool useGap = gapServes(request.gap, request.targetMm, voxelMm);
  const Vec3f axisHint = useGap ? request.gap.axis : normalize(request.targetMm - request.eyeMm);
  const LensPathProbe probe =
      makeLensPathProbe(volume, ranges, bakeTransferFunction(transferFunction), request.targetMm, axisHint,
                        request.targetBoundsMm, regions);
  LensPath result;
  if (!request.userPath.empty()) {
    result.kind = LensPathKind::kUser;
    result.waypoints = request.userPath;
    result.opacity = centreLineOpacity(probe, request.eyeMm, request.userPath, request.targetMm);
    return result;
  }
  result.opacity = centreLineOpacity(probe, request.eyeMm, {}, request.targetMm);
  if (result.opacity <= L::kMaxFreeOpacity) return result;  // kStraight
  if (useGap) {
    // The passage's mouth first: from there the leg to the target runs down the axis of the opening, through
    // every layer the axis passed; then the narrowest point itself.
    float bestOpacity = std::numeric_limits<float>::infinity();
    for (const Vec3f& waypoint : {request.gap.mouthMm, request.gap.narrowestMm}) {
      const float opacity = centreLineOpacity(probe, request.eyeMm, {waypoint}, request.targetMm);
      if (opacity <= L::kMaxFreeOpacity && opacity < bestOpacity) {
        bestOpacity = opacity;
        result.kind = LensPathKind::kThroughGap;
        result.waypoints = {waypoint};
        result.opacity = opacity;
      }
    }
    if (result.kind == LensPathKind::kThroughGap) return result;
  }
  if (!request.allowSearch) {
    result.kind = LensPathKind::kNoFreePath;
    result.searchDeferred = true;
    result.waypoints = request.lastFreePath;
    return result;
  }
  LensPath searched = searchLensPath(probe, request.eyeMm, request.targetMm, solver);
  if (searched.kind == LensPathKind::kSearched) return searched;
  searched.waypoints = request.lastFreePath;
  searched.opacity = centreLineOpacity(probe, request.eyeMm, searched.waypoints, request.targetMm);
  return searched;
}

LensPath chooseLensPath(const LoadedVolume& volume, const TransferFunction& transferFunction,
                        const LensPathRequest& request, const LensPathGridSolver& solver) {
  return chooseLensPath(volume.volume, &volume.ranges, transferFunction, request, solver);
}

LensGap findLensGap(const LoadedVolume& volume, const TransferFunction& transferFunction, Vec3f eyeMm, Vec3f targetMm,
                    const std::optional<BoxMm>& ownWithin) {
  return findLensGap(volume.volume, transferFunction, eyeMm, targetMm, ownWithin);
}

std::vector<Vec3f> blendLensPaths(Vec3f eyeMm, Vec3f targetMm, const std::vector<Vec3f>& from,
                                  const std::vector<Vec3f>& to, float t) {
  if (std::isnan(t) || t >= 1.f) return to;
  if (t <= 0.f) return from;
  const float eased = smoothstepf(0.f, 1.f, t);
  struct Polyline {
    std::vector<Vec3f> points;
    std::vector<float> at;  // share of the length up to each point
  };
  auto polyline = [&](const std::vector<Vec3f>& waypoints) {
    Polyline line;
    line.points.push_back(eyeMm);
    line.points.insert(line.points.end(), waypoints.begin(), waypoints.end());
    line.points.push_back(targetMm);
    float total = 0.f;
    line.at.push_back(0.f);
    for (std::size_t i = 1; i < line.points.size(); ++i) {
      total += length(line.points[i] - line.points[i - 1]);
      line.at.push_back(total);
    }
    for (float& a : line.at) a = total > 0.f ? a / total : 0.f;
    return line;
  };
  const Polyline a = polyline(from), b = polyline(to);
  auto pointAt = [](const Polyline& line, float share) {
    for (std::size_t i = 1; i < line.points.size(); ++i) {
      if (share <= line.at[i] || i + 1 == line.points.size()) {
        const float span = line.at[i] - line.at[i - 1];
        const float u = span > 0.f ? std::clamp((share - line.at[i - 1]) / span, 0.f, 1.f) : 1.f;
        return line.points[i - 1] + (line.points[i] - line.points[i - 1]) * u;
      }
    }
    return line.points.back();
  };
  // Corners of both: `to`'s first (they must all stay), then `from`'s.
  constexpr float kSameShare = 1e-4f;
  std::vector<float> shares;
  auto addShare = [&](float s) {
    if (!(s > kSameShare && s < 1.f - kSameShare)) return;
    for (float have : shares)
      if (std::fabs(have - s) < kSameShare) return;
    shares.push_back(s);
  };
  for (std::size_t i = 1; i + 1 < b.at.size(); ++i) addShare(b.at[i]);
  const std::size_t fromTo = shares.size();
  std::vector<float> fromShares;
  for (std::size_t i = 1; i + 1 < a.at.size(); ++i) fromShares.push_back(a.at[i]);
  // Too many corners together: drop `from`'s most crowded ones first.
  while (fromTo + fromShares.size() > static_cast<std::size_t>(kMaxLensWaypoints) && !fromShares.empty()) {
    std::size_t drop = 0;
    float crowd = std::numeric_limits<float>::infinity();
    for (std::size_t i = 0; i < fromShares.size(); ++i) {
      float nearest = std::numeric_limits<float>::infinity();
      for (float s : shares) nearest = std::min(nearest, std::fabs(s - fromShares[i]));
      for (std::size_t j = 0; j < fromShares.size(); ++j)
        if (j != i) nearest = std::min(nearest, std::fabs(fromShares[j] - fromShares[i]));
      if (nearest < crowd) {
        crowd = nearest;
        drop = i;
      }
    }
    fromShares.erase(fromShares.begin() + static_cast<std::ptrdiff_t>(drop));
  }
  for (float s : fromShares) addShare(s);
  shares.resize(std::min(shares.size(), static_cast<std::size_t>(kMaxLensWaypoints)));
  std::sort(shares.begin(), shares.end());
  // Blended pairs; points that would make a leg of no length are left out.
  const float minLegMm = 1e-4f * std::max(length(targetMm - eyeMm), 1e-3f);
  std::vector<Vec3f> out;
  Vec3f last = eyeMm;
  for (float s : shares) {
    const Vec3f pa = pointAt(a, s), pb = pointAt(b, s);
    const Vec3f p = pa + (pb - pa) * eased;
    if (length(p - last) <= minLegMm || length(targetMm - p) <= minLegMm) continue;
    out.push_back(p);
    last = p;
  }
  return out;
}

void LensPathFade::retarget(Vec3f eyeMm, Vec3f targetMm, const std::vector<Vec3f>& next) {
  auto same = [](const std::vector<Vec3f>& x, const std::vector<Vec3f>& y) {
    if (x.size() != y.size()) return false;
    for (std::size_t i = 0; i < x.size(); ++i)
      if (x[i].x != y[i].x || x[i].y != y[i].y || x[i].z != y[i].z) return false;
    return true;
  };
  if (same(next, to)) return;
  from = shown(eyeMm, targetMm);
  to = next;
  progress = 0.f;
}

}  // namespace unveil
