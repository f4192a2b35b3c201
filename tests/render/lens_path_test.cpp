// The lens's automatic path: gap memory, the choice of centre line, the grid search, the fade between paths, the
// lens invariants on automatic paths, and the share of a target the lens keeps showing while the camera orbits.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/demo/gap_scenes.h"
#include "render/lens/lens_path.h"
#include "render/lens/lens_path_grid.h"
#include "render/volume/host_sampler.h"
#include "render/volume/loaded_volume.h"
#include "render_test_util.h"

namespace unveil {
namespace {

using test::makeFieldVolume;
using test::renderCpu;

constexpr float kValue = 0.8f;  // target and occluders alike

TransferFunction opaqueAbove(float threshold) {
  return test::stepTransferFunction(threshold, Vec4f{1.f, 0.8f, 0.5f, 0.9f});
}

struct Hole {
  float x, z, radius;
};

// 48^3: a target sphere of radius 5 at y = 32, and plates three voxels thick at the given depths, each with one
// hole (or none).
Volume platesScene(const std::vector<std::pair<float, std::optional<Hole>>>& plates, bool withTarget = true) {
  return makeFieldVolume(48, [=](Vec3f p) {
    if (withTarget && length(p - Vec3f{24, 32, 24}) < 5.f) return kValue;
    for (const auto& [y, hole] : plates) {
      if (p.y < y || p.y > y + 3.f) continue;
      if (hole && std::hypot(p.x - hole->x, p.z - hole->z) < hole->radius) continue;
      return kValue;
    }
    return 0.f;
  });
}

const Vec3f kEye{24, -120, 24};
const Vec3f kTarget{24, 27.5f, 24};  // on the sphere's front, as a pick would find it

LensPathRequest requestFrom(Vec3f eye, Vec3f target) {
  LensPathRequest r;
  r.eyeMm = eye;
  r.targetMm = target;
  return r;
}

// The eye turned about the target, about z.
Vec3f eyeTurned(float degrees) { return kTarget + rotateAbout(kEye - kTarget, Vec3f{0, 0, 1}, radiansFromDegrees(degrees)); }

// Where the polyline eye -> waypoints -> target crosses the plane y = planeY (the first crossing).
bool crossing(Vec3f eye, const std::vector<Vec3f>& waypoints, Vec3f target, float planeY, Vec3f& at) {
  std::vector<Vec3f> points{eye};
  points.insert(points.end(), waypoints.begin(), waypoints.end());
  points.push_back(target);
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    const Vec3f a = points[i], b = points[i + 1];
    if ((a.y - planeY) * (b.y - planeY) > 0.f || a.y == b.y) continue;
    at = a + (b - a) * ((planeY - a.y) / (b.y - a.y));
    return true;
  }
  return false;
}

TEST(LensGap, FindsTheNarrowestPointOfThePassage) {
  const Volume v = platesScene({{14.f, Hole{24, 24, 3.f}}});
  const LensGap gap = findLensGap(v, opaqueAbove(0.4f), kEye, kTarget);
  ASSERT_TRUE(gap.found);
  EXPECT_FALSE(gap.axisBlocked);
  EXPECT_GE(gap.narrowestMm.y, 13.5f);
  EXPECT_LE(gap.narrowestMm.y, 17.5f);
  EXPECT_NEAR(gap.narrowestMm.x, 24.f, 1e-3f);
  EXPECT_GT(gap.narrowestRadiusMm, 2.f);
  EXPECT_LT(gap.narrowestRadiusMm, 4.f);
  EXPECT_LT(gap.mouthMm.y, gap.narrowestMm.y) << "the mouth is on the eye's side of the passage";
  EXPECT_GT(gap.mouthMm.y, 0.f);
  EXPECT_NEAR(dot(gap.axis, Vec3f{0, 1, 0}), 1.f, 1e-5f);
}

TEST(LensGap, OpenSpaceKeepsNoGap) {
  const LensGap gap = findLensGap(platesScene({}), opaqueAbove(0.4f), kEye, kTarget);
  EXPECT_FALSE(gap.found);
  EXPECT_FALSE(gap.axisBlocked);
}

TEST(LensGap, AWallOnTheAxisIsReported) {
  const LensGap gap = findLensGap(platesScene({{14.f, std::nullopt}}), opaqueAbove(0.4f), kEye, kTarget);
  EXPECT_FALSE(gap.found);
  EXPECT_TRUE(gap.axisBlocked);
}

TEST(LensGap, HostilePositionsAreRefused) {
  const Volume v = platesScene({});
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(findLensGap(v, opaqueAbove(0.4f), Vec3f{nan, 0, 0}, kTarget), LensPathError);
  EXPECT_THROW(findLensGap(v, opaqueAbove(0.4f), kEye, Vec3f{24, 1e9f, 24}), LensPathError);
  EXPECT_THROW(findLensGap(v, opaqueAbove(0.4f), kTarget, kTarget), LensPathError);
  EXPECT_THROW(chooseLensPath(v, nullptr, opaqueAbove(0.4f), requestFrom(kEye, Vec3f{nan, 1, 1})), LensPathError);
  LensPathRequest tooMany = requestFrom(kEye, kTarget);
  tooMany.userPath.assign(kMaxLensWaypoints + 1, Vec3f{24, 10, 24});
  EXPECT_THROW(chooseLensPath(v, nullptr, opaqueAbove(0.4f), tooMany), LensPathError);
}

TEST(LensPathChoice, StraightWhileTheAxisIsFree) {
  const Volume v = platesScene({{14.f, Hole{24, 24, 3.f}}});
  const LensPath path = chooseLensPath(v, nullptr, opaqueAbove(0.4f), requestFrom(kEye, kTarget));
  EXPECT_EQ(path.kind, LensPathKind::kStraight);
  EXPECT_TRUE(path.waypoints.empty());
  EXPECT_LT(path.opacity, 0.01f);
}

TEST(LensPathChoice, ThroughTheKeptGapOnceTheEyeHasMoved) {
  const Volume v = platesScene({{14.f, Hole{24, 24, 3.f}}});
  const TransferFunction tf = opaqueAbove(0.4f);
  LensPathRequest request = requestFrom(eyeTurned(20.f), kTarget);
  request.gap = findLensGap(v, tf, kEye, kTarget);
  ASSERT_TRUE(request.gap.found);
  const LensPath path = chooseLensPath(v, nullptr, tf, request);
  ASSERT_EQ(path.kind, LensPathKind::kThroughGap);
  ASSERT_EQ(path.waypoints.size(), 1u);
  EXPECT_EQ(length(path.waypoints[0] - request.gap.mouthMm), 0.f);
  EXPECT_LE(path.opacity, LensPathLimits::kMaxFreeOpacity);
  // The straight axis from there is blocked: that is why the gap was used.
  const LensPathProbe probe = makeLensPathProbe(v, nullptr, bakeTransferFunction(tf), kTarget, request.gap.axis);
  EXPECT_GT(centreLineOpacity(probe, request.eyeMm, {}, kTarget), 0.9f);
  // A gap kept for another target serves nothing.
  request.gap.targetMm = kTarget + Vec3f{0, 0, 6};
  EXPECT_NE(chooseLensPath(v, nullptr, tf, request).kind, LensPathKind::kThroughGap);
}

TEST(LensPathChoice, TheUserPathWins) {
  const Volume v = platesScene({{14.f, Hole{24, 24, 3.f}}});
  LensPathRequest request = requestFrom(kEye, kTarget);
  request.userPath = {Vec3f{10, 5, 20}};
  const LensPath path = chooseLensPath(v, nullptr, opaqueAbove(0.4f), request);
  EXPECT_EQ(path.kind, LensPathKind::kUser);
  ASSERT_EQ(path.waypoints.size(), 1u);
  EXPECT_EQ(path.waypoints[0].x, 10.f);
}

TEST(LensPathChoice, ASearchFindsAHoleOffTheAxis) {
  const Hole hole{34, 24, 3.5f};
  const Volume v = platesScene({{18.f, hole}});
  const BrickRanges ranges = computeBrickRanges(v);
  const LensPath path = chooseLensPath(v, &ranges, opaqueAbove(0.4f), requestFrom(kEye, kTarget));
  ASSERT_EQ(path.kind, LensPathKind::kSearched);
  ASSERT_GE(path.waypoints.size(), 1u);
  EXPECT_LE(path.waypoints.size(), static_cast<std::size_t>(LensPathLimits::kMaxAutoWaypoints));
  EXPECT_LE(path.opacity, LensPathLimits::kMaxFreeOpacity);
  EXPECT_TRUE(path.search.ran);
  EXPECT_EQ(path.search.cellVoxels, 1);
  Vec3f at;
  ASSERT_TRUE(crossing(kEye, path.waypoints, kTarget, 19.5f, at));
  EXPECT_LT(std::hypot(at.x - hole.x, at.z - hole.z), hole.radius) << "the centre line passes the plate in its hole";
  // Without the brick ranges the traces sample every step instead of skipping: the same path.
  const LensPath unskipped = chooseLensPath(v, nullptr, opaqueAbove(0.4f), requestFrom(kEye, kTarget));
  ASSERT_EQ(unskipped.waypoints.size(), path.waypoints.size());
  for (std::size_t i = 0; i < path.waypoints.size(); ++i) EXPECT_EQ(length(unskipped.waypoints[i] - path.waypoints[i]), 0.f);
}

// A session between searches: no search runs, the last free path is kept and the answer says the search waits.
TEST(LensPathChoice, ASearchNotAllowedIsDeferredWithTheLastFreePath) {
  const Volume v = platesScene({{18.f, Hole{34, 24, 3.5f}}});
  LensPathRequest request = requestFrom(kEye, kTarget);
  request.lastFreePath = {Vec3f{30, 10, 24}};
  request.allowSearch = false;
  const LensPath deferred = chooseLensPath(v, nullptr, opaqueAbove(0.4f), request);
  EXPECT_TRUE(deferred.searchDeferred);
  EXPECT_FALSE(deferred.search.ran);
  EXPECT_EQ(deferred.kind, LensPathKind::kNoFreePath);
  ASSERT_EQ(deferred.waypoints.size(), 1u);
  EXPECT_EQ(deferred.waypoints[0].x, 30.f);
  // Where the straight axis is free nothing waits: the answer is the straight axis.
  const Volume open = platesScene({});
  const LensPath straight = chooseLensPath(open, nullptr, opaqueAbove(0.4f), request);
  EXPECT_FALSE(straight.searchDeferred);
  EXPECT_EQ(straight.kind, LensPathKind::kStraight);
  request.allowSearch = true;
  const LensPath searched = chooseLensPath(v, nullptr, opaqueAbove(0.4f), request);
  EXPECT_FALSE(searched.searchDeferred);
  EXPECT_EQ(searched.kind, LensPathKind::kSearched);
}

TEST(LensPathChoice, ASearchThreadsTwoHolesOnOppositeSides) {
  const Hole front{36, 24, 3.5f}, back{13, 24, 3.5f};
  const Volume v = platesScene({{8.f, front}, {20.f, back}});
  const LensPath path = chooseLensPath(v, nullptr, opaqueAbove(0.4f), requestFrom(kEye, kTarget));
  ASSERT_EQ(path.kind, LensPathKind::kSearched);
  EXPECT_GE(path.waypoints.size(), 2u);
  EXPECT_LE(path.waypoints.size(), static_cast<std::size_t>(LensPathLimits::kMaxAutoWaypoints));
  Vec3f at;
  ASSERT_TRUE(crossing(kEye, path.waypoints, kTarget, 9.5f, at));
  EXPECT_LT(std::hypot(at.x - front.x, at.z - front.z), front.radius);
  ASSERT_TRUE(crossing(kEye, path.waypoints, kTarget, 21.5f, at));
  EXPECT_LT(std::hypot(at.x - back.x, at.z - back.z), back.radius);
}

TEST(LensPathChoice, AFarEyeAndAnEyeInsideTheVolumeAreHandled) {
  const Hole hole{34, 24, 3.5f};
  const Volume v = platesScene({{18.f, hole}});
  // An eye kilometres away: the lines are clipped to the volume, the search ends as from nearby.
  const LensPath far = chooseLensPath(v, nullptr, opaqueAbove(0.4f), requestFrom(Vec3f{24, -1e6f, 24}, kTarget));
  ASSERT_EQ(far.kind, LensPathKind::kSearched);
  Vec3f at;
  ASSERT_TRUE(crossing(Vec3f{24, -1e6f, 24}, far.waypoints, kTarget, 19.5f, at));
  EXPECT_LT(std::hypot(at.x - hole.x, at.z - hole.z), hole.radius);
  // An eye inside the volume, in front of the plate: its own cell seeds the search.
  const Vec3f inside{20, 6, 24};
  const LensPath near = chooseLensPath(v, nullptr, opaqueAbove(0.4f), requestFrom(inside, kTarget));
  ASSERT_EQ(near.kind, LensPathKind::kSearched);
  ASSERT_TRUE(crossing(inside, near.waypoints, kTarget, 19.5f, at));
  EXPECT_LT(std::hypot(at.x - hole.x, at.z - hole.z), hole.radius);
}

TEST(LensPathChoice, NoFreePathKeepsTheLastFreeOne) {
  // The target sealed in a box.
  const Volume v = makeFieldVolume(48, [](Vec3f p) {
    const Vec3f d = p - Vec3f{24, 32, 24};
    if (length(d) < 5.f) return kValue;
    const float box = std::max({std::fabs(d.x), std::fabs(d.y), std::fabs(d.z)});
    return box > 9.f && box < 12.f ? kValue : 0.f;
  });
  LensPathRequest request = requestFrom(kEye, kTarget);
  request.lastFreePath = {Vec3f{20, 10, 24}};
  const LensPath path = chooseLensPath(v, nullptr, opaqueAbove(0.4f), request);
  EXPECT_EQ(path.kind, LensPathKind::kNoFreePath);
  ASSERT_EQ(path.waypoints.size(), 1u);
  EXPECT_EQ(path.waypoints[0].x, 20.f);
  EXPECT_TRUE(path.search.ran);
}

// A volume of smooth random-looking material, for the grid's own checks.
Volume cloudVolume() {
  return makeFieldVolume(40, [](Vec3f p) {
    return 0.5f + 0.45f * std::sin(p.x * 0.7f) * std::cos(p.y * 0.5f + 1.f) * std::sin(p.z * 0.9f + 0.3f);
  });
}

TEST(LensPathGrid, CellLevelsBoundTheOpacityOfEverySampleInThem) {
  const Volume v = cloudVolume();
  const std::vector<Vec4f> lut = bakeTransferFunction(
      TransferFunction{{{0.f, Vec4f{0, 0, 0, 0}}, {0.45f, Vec4f{0, 0, 0, 0}}, {0.5f, Vec4f{1, 1, 1, 0.05f}},
                        {0.8f, Vec4f{1, 1, 1, 0.6f}}, {1.f, Vec4f{1, 1, 1, 0.6f}}}});
  LensPathProbe probe = makeLensPathProbe(v, nullptr, lut, Vec3f{20, 30, 20}, Vec3f{0, 1, 0});
  probe.region = TargetRegion{};  // no target: every cell is classified by its material
  const LensPathGridProblem problem = makeLensPathGridProblem(probe, Vec3f{20, -80, 20}, Vec3f{20, 30, 20});
  LensPathGridField field;
  classifyLensPathGridCpu(v, problem, field);
  const TransferFunctionView view{lut.data(), static_cast<int>(lut.size())};
  int walls = 0, faint = 0, clear = 0;
  std::uint32_t seed = 12345u;
  auto random01 = [&] {
    seed = seed * 1664525u + 1013904223u;
    return static_cast<float>(seed >> 8) / static_cast<float>(1u << 24);
  };
  withHostSampler(v, [&](const auto& sampler) {
    for (std::uint32_t cell = 0; cell < problem.cellCount(); cell += 7) {
      const std::uint8_t level = field.levels[cell];
      if (level == kPathLevelTarget) continue;
      if (level == kPathLevelWall) {
        ++walls;
        continue;
      }
      level == 0 ? ++clear : ++faint;
      const float bound = level == 0 ? 0.f : static_cast<float>(level) / (kPathOpacityLevels - 1) * kPathWallOpacity;
      const Vec3f center = pathCellCenterMm(problem, cell) / v.spacingMm();
      const float half = 0.5f * static_cast<float>(problem.grid.cellVoxels);
      for (int k = 0; k < 8; ++k) {
        const Vec3f q = center + Vec3f{random01() - 0.5f, random01() - 0.5f, random01() - 0.5f} * (2.f * half * 0.999f);
        const float alpha = lookupTransferFunction(view, sampler.sample(q)).w;
        ASSERT_LE(alpha, bound + 1e-6f) << "cell " << cell << " level " << int(level);
      }
    }
  });
  EXPECT_GT(walls, 10);
  EXPECT_GT(faint, 10);
  EXPECT_GT(clear, 10);
}

// Rounds of relaxation to a fixed point with the shared move rules, as the GPU computes the field.
std::vector<std::uint32_t> relaxedCosts(const LensPathGridProblem& p, const LensPathGridField& classified) {
  const PathGrid& g = p.grid;
  std::vector<std::uint32_t> cost(p.cellCount(), kPathUnreached);
  for (const PathSeed& s : p.seeds)
    if (classified.multipliers[s.cell] != kPathWallMultiplier) cost[s.cell] = s.cost;
  auto multiplierAt = [&](int x, int y, int z) -> std::uint16_t {
    return pathCellInside(g, x, y, z) ? classified.multipliers[pathCellIndex(g, x, y, z)] : kPathWallMultiplier;
  };
  // Sweeps in index order and back, until one changes nothing.
  for (bool changed = true, forward = true; changed; forward = !forward) {
    changed = false;
    for (std::uint32_t k = 0; k < p.cellCount(); ++k) {
      const std::uint32_t i = forward ? k : p.cellCount() - 1 - k;
      const std::uint16_t mb = classified.multipliers[i];
      if (mb == kPathWallMultiplier) continue;
      const Vec3i b = pathCellOf(g, i);
      for (int m = 0; m < kPathMoves; ++m) {
        const Vec3i o = pathMoveOffset(m);
        const Vec3i a{b.x - o.x, b.y - o.y, b.z - o.z};
        if (!pathCellInside(g, a.x, a.y, a.z)) continue;
        const std::uint32_t ca = cost[pathCellIndex(g, a.x, a.y, a.z)];
        if (ca == kPathUnreached || !pathMoveClear(multiplierAt, a, o)) continue;
        const std::uint32_t next = pathCostAdd(ca, pathMoveCost(p.moveLength[static_cast<std::size_t>(m)], mb));
        if (next < cost[i]) {
          cost[i] = next;
          changed = true;
        }
      }
    }
  }
  return cost;
}

TEST(LensPathGrid, BestFirstSearchAgreesWithRelaxationOnThePath) {
  const Volume v = platesScene({{8.f, Hole{36, 24, 3.5f}}, {20.f, Hole{13, 24, 3.5f}}});
  const std::vector<Vec4f> lut = bakeTransferFunction(opaqueAbove(0.4f));
  const LensPathProbe probe = makeLensPathProbe(v, nullptr, lut, kTarget, Vec3f{0, 1, 0});
  const LensPathGridProblem problem = makeLensPathGridProblem(probe, kEye, kTarget, LensPathGridLimits::kRetryWiden);
  const LensPathGridField best = solveLensPathGridCpu(v, problem);
  ASSERT_NE(best.goalCost, kPathUnreached);
  LensPathGridField relaxed = best;
  relaxed.costs = relaxedCosts(problem, best);
  EXPECT_EQ(relaxed.costs[problem.goalCell], best.goalCost);
  const std::vector<std::uint32_t> a = tracePathCells(problem, best), b = tracePathCells(problem, relaxed);
  ASSERT_GT(a.size(), 10u);
  EXPECT_EQ(a, b) << "equal fields give equal paths";
  for (std::uint32_t cell : a) EXPECT_EQ(best.costs[cell], relaxed.costs[cell]);
  // The best-first search settles fewer cells than there are.
  EXPECT_LT(best.work, problem.cellCount());
}

TEST(LensPathGrid, SeedsFaceTheEyeAndSeeIt) {
  const Volume v = platesScene({{18.f, Hole{34, 24, 3.5f}}});
  const std::vector<Vec4f> lut = bakeTransferFunction(opaqueAbove(0.4f));
  const LensPathProbe probe = makeLensPathProbe(v, nullptr, lut, kTarget, Vec3f{0, 1, 0});
  const LensPathGridProblem problem = makeLensPathGridProblem(probe, kEye, kTarget);
  ASSERT_FALSE(problem.seeds.empty());
  EXPECT_LE(problem.seeds.size(), static_cast<std::size_t>(LensPathGridLimits::kMaxSeedLines));
  for (const PathSeed& s : problem.seeds) {
    const Vec3f center = pathCellCenterMm(problem, s.cell);
    // The eye looks along +y: the seeds' layer lies across it, a little before the plate.
    EXPECT_LT(center.y, 18.f);
    EXPECT_GT(center.y, 18.f - LensPathGridLimits::kSeedMarginVoxels - 2.f);
    EXPECT_FALSE(traceSegment(probe, kEye, center, 0.f, true).wall);
    EXPECT_GE(s.cost, static_cast<std::uint32_t>(length(center - kEye) / problem.voxelMm * kPathCostPerVoxel));
  }
  // The grid starts before the plate, the first wall on the axis, and holds the target.
  EXPECT_LT((static_cast<float>(problem.grid.firstVoxel.y) + 0.5f) * v.spacingMm().y, 18.f);
  std::uint32_t cell;
  ASSERT_TRUE(pathCellAtMm(problem, kTarget, cell));
  EXPECT_EQ(cell, problem.goalCell);
  EXPECT_THROW(makeLensPathGridProblem(probe, Vec3f{0, std::numeric_limits<float>::infinity(), 0}, kTarget), LensPathError);
}

// Two plates with holes on opposite sides of the axis before a sphere, in any voxel type (the GPU parity test's
// scene): every type stores values above the table's opaque threshold where there is material.
Volume holesInType(VoxelType type, int n) {
  Volume v(type, Vec3i{n, n, n}, Vec3f{1.f, 1.f, 1.f});
  const float high = type == VoxelType::kUint8 ? 200.f : (type == VoxelType::kUint16 ? 50000.f : 0.8f);
  v.setValueRange(0.f, type == VoxelType::kUint8 ? 255.f : (type == VoxelType::kUint16 ? 65535.f : 1.f));
  const float c = 0.5f * static_cast<float>(n);
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f p{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, static_cast<float>(z) + 0.5f};
        bool solid = length(p - Vec3f{c, 0.66f * static_cast<float>(n), c}) < 0.1f * static_cast<float>(n);
        const float y0 = 0.2f * static_cast<float>(n), y1 = 0.42f * static_cast<float>(n);
        if (p.y > y0 && p.y < y0 + 3.f && std::hypot(p.x - c - 0.25f * static_cast<float>(n), p.z - c) > 3.5f) solid = true;
        if (p.y > y1 && p.y < y1 + 3.f && std::hypot(p.x - c + 0.22f * static_cast<float>(n), p.z - c) > 3.5f) solid = true;
        if (solid) v.setRaw(x, y, z, high);
      }
  return v;
}

// Every cell's level from all raw values of its window, read one by one and clamped like the sampler (what the
// card's classify kernel does), the target's cells marked.
std::vector<std::uint8_t> levelsVoxelByVoxel(const Volume& v, const LensPathGridProblem& p) {
  const PathGrid& g = p.grid;
  const int c = g.cellVoxels;
  const Vec3i d = v.dims();
  std::vector<std::uint8_t> levels(p.cellCount());
  for (std::uint32_t i = 0; i < p.cellCount(); ++i) {
    const Vec3i cell = pathCellOf(g, i);
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (int z = 0; z <= c; ++z)
      for (int y = 0; y <= c; ++y)
        for (int x = 0; x <= c; ++x) {
          const float raw = v.rawAt(std::clamp(g.firstVoxel.x + c * cell.x + x, 0, d.x - 1),
                                  std::clamp(g.firstVoxel.y + c * cell.y + y, 0, d.y - 1),
                                  std::clamp(g.firstVoxel.z + c * cell.z + z, 0, d.z - 1));
          lo = std::min(lo, raw);
          hi = std::max(hi, raw);
        }
    levels[i] = classifyPathCell(p.classifier(), lo, hi);
  }
  for (std::uint32_t i : p.targetCells) levels[i] = kPathLevelTarget;
  return levels;
}

TEST(LensPathGrid, EveryVoxelTypeClassifiesAndSolvesTheSameScene) {
  const std::vector<Vec4f> lut = bakeTransferFunction(opaqueAbove(0.4f));
  const Vec3f eye{32, -150, 32}, target{32, 0.66f * 64.f - 6.5f, 32};
  std::vector<LensPathGridField> reference;  // the uint8 volume's fields, per widening
  for (VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
    const LoadedVolume volume("holes", holesInType(type, 64));
    const LensPathProbe probe = makeLensPathProbe(volume.volume, &volume.ranges, lut, target, normalize(target - eye));
    int k = 0;
    for (float widen : {1.f, LensPathGridLimits::kRetryWiden}) {
      const std::string name = std::string(voxelTypeName(type)) + " widen " + std::to_string(widen);
      const LensPathGridProblem problem = makeLensPathGridProblem(probe, eye, target, widen);
      const LensPathGridField field = solveLensPathGridCpu(volume.volume, problem);
      const std::vector<std::uint8_t> direct = levelsVoxelByVoxel(volume.volume, problem);
      std::size_t differ = 0;
      for (std::size_t i = 0; i < direct.size(); ++i) differ += direct[i] != field.levels[i];
      EXPECT_EQ(differ, 0u) << name << ": cells whose level is not that of their voxels";
      if (type == VoxelType::kUint8) {
        // Only the wider grid reaches round both plates to the second hole.
        if (widen > 1.f) {
          EXPECT_NE(field.goalCost, kPathUnreached) << name;
        }
        reference.push_back(field);
      } else {
        EXPECT_EQ(field.levels, reference[std::size_t(k)].levels) << name;
        EXPECT_EQ(field.multipliers, reference[std::size_t(k)].multipliers) << name;
        EXPECT_EQ(field.goalCost, reference[std::size_t(k)].goalCost) << name;
      }
      ++k;
    }
  }
}

float distanceToPolyline(Vec3f p, const std::vector<Vec3f>& points) {
  float best = std::numeric_limits<float>::infinity();
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    const Vec3f a = points[i], ab = points[i + 1] - a;
    const float t = std::clamp(dot(p - a, ab) / dot(ab, ab), 0.f, 1.f);
    best = std::min(best, length(p - (a + ab * t)));
  }
  return best;
}

TEST(LensPathBlend, TheEndsAreThePathsThemselves) {
  const std::vector<Vec3f> from{Vec3f{20, 5, 24}}, to{Vec3f{30, 10, 24}, Vec3f{26, 20, 24}};
  EXPECT_EQ(blendLensPaths(kEye, kTarget, from, to, 0.f).size(), 1u);
  EXPECT_EQ(blendLensPaths(kEye, kTarget, from, to, -1.f)[0].x, 20.f);
  const std::vector<Vec3f> end = blendLensPaths(kEye, kTarget, from, to, 1.f);
  ASSERT_EQ(end.size(), 2u);
  EXPECT_EQ(end[1].y, 20.f);
  EXPECT_EQ(blendLensPaths(kEye, kTarget, from, to, std::numeric_limits<float>::quiet_NaN()).size(), 2u);
}

TEST(LensPathBlend, AStraightAxisBendsTowardsTheGapWithoutJumps) {
  const Vec3f gap{28, 14, 24};
  const std::vector<Vec3f> straight, bent{gap};
  std::vector<Vec3f> previous = blendLensPaths(kEye, kTarget, straight, bent, 0.001f);
  ASSERT_EQ(previous.size(), 1u);
  EXPECT_LT(distanceToPolyline(previous[0], {kEye, kTarget}), 1e-3f) << "it starts on the straight axis";
  const float reach = distanceToPolyline(gap, {kEye, kTarget});
  constexpr float kStep = 0.05f;
  for (float t = kStep; t < 1.f; t += kStep) {
    const std::vector<Vec3f> now = blendLensPaths(kEye, kTarget, straight, bent, t);
    ASSERT_EQ(now.size(), 1u);
    // Smoothstep's slope is at most 1.5: no step moves the waypoint by more than that share of the way.
    EXPECT_LE(length(now[0] - previous[0]), 1.5f * kStep * length(gap - previous[0]) + reach * kStep * 1.5f + 1e-3f);
    previous = now;
  }
  EXPECT_LT(length(previous[0] - gap), 0.05f * reach);
}

TEST(LensPathBlend, PathsOfDifferentLengthsMeetWithinTheLimit) {
  std::vector<Vec3f> from, to;
  for (float i = 1.f; i <= 5.f; i += 1.f) from.push_back(kEye + (kTarget - kEye) * (0.15f * i) + Vec3f{2.f * i, 0, 0});
  for (float i = 1.f; i <= 7.f; i += 1.f) to.push_back(kEye + (kTarget - kEye) * (0.12f * i) + Vec3f{0, 0, 1.5f * i});
  for (float t : {0.001f, 0.3f, 0.7f, 0.999f}) EXPECT_LE(blendLensPaths(kEye, kTarget, from, to, t).size(), static_cast<std::size_t>(kMaxLensWaypoints));
  // Near its end the fade shows `to`'s shape: every point on `to`'s polyline.
  std::vector<Vec3f> toLine{kEye};
  toLine.insert(toLine.end(), to.begin(), to.end());
  toLine.push_back(kTarget);
  for (const Vec3f& p : blendLensPaths(kEye, kTarget, from, to, 0.9999f)) EXPECT_LT(distanceToPolyline(p, toLine), 0.01f);
}

TEST(LensPathBlend, AFadeRetargetedHalfwayStartsFromWhatShows) {
  LensPathFade fade;
  fade.retarget(kEye, kTarget, {Vec3f{28, 14, 24}});
  EXPECT_EQ(fade.progress, 0.f);
  EXPECT_TRUE(fade.from.empty());
  fade.progress = 0.5f;
  const std::vector<Vec3f> shown = fade.shown(kEye, kTarget);
  fade.retarget(kEye, kTarget, {Vec3f{18, 10, 24}});
  EXPECT_EQ(fade.progress, 0.f);
  const std::vector<Vec3f> again = fade.shown(kEye, kTarget);
  ASSERT_EQ(again.size(), shown.size());
  for (std::size_t i = 0; i < shown.size(); ++i) EXPECT_EQ(length(again[i] - shown[i]), 0.f);
  // The same goal again changes nothing.
  fade.progress = 0.4f;
  fade.retarget(kEye, kTarget, {Vec3f{18, 10, 24}});
  EXPECT_EQ(fade.progress, 0.4f);
}

// The lens view of the gap scene after an orbit, with the path the session would show.
struct OrbitedLens {
  GapScene scene;
  RenderView view;
  LensPath path;
};

OrbitedLens orbitedLens(float yawDegrees) {
  OrbitedLens o{makeGapScene(GapSceneSpec{}), {}, {}};
  GapOrbitSettings settings;
  settings.yawDegrees = {0.f};
  settings.pitchDegrees = {};
  settings.straightToo = false;
  const GapOrbitResult opened = measureGapOrbit(o.scene, settings);
  LensPathRequest request = requestFrom(orbitAboutCenter(o.scene.camera, yawDegrees, 0.f).eye, opened.targetMm);
  request.gap = opened.gap;
  o.path = chooseLensPath(o.scene.withTarget, nullptr, o.scene.transferFunction, request);
  o.view = gapOrbitView(o.scene, settings, opened.targetMm, yawDegrees, 0.f, o.path.waypoints);
  return o;
}

float lensRadiusOf(const LensSettings& lens, int x, int y) {
  const float dx = static_cast<float>(x) + 0.5f - lens.centerPx.x, dy = static_cast<float>(y) + 0.5f - lens.centerPx.y;
  return std::sqrt(dx * dx + dy * dy) / lens.radiusPx;
}

// Invariants 1 and 2 of docs/lens.md on an automatic path: outside the lens nothing changes, progress 0 is the
// render without a lens.
TEST(LensInvariantsOnAutoPaths, OutsideTheLensAndAtZeroProgressNothingChanges) {
  const OrbitedLens o = orbitedLens(15.f);
  ASSERT_EQ(o.path.kind, LensPathKind::kThroughGap);
  RenderView plainView = o.view;
  plainView.lens.reset();
  const ImageRgba8 plain = renderCpu(o.scene.withTarget, plainView), lensed = renderCpu(o.scene.withTarget, o.view);
  int outside = 0, changedInside = 0;
  for (int y = 0; y < plain.height; ++y)
    for (int x = 0; x < plain.width; ++x) {
      if (lensRadiusOf(*o.view.lens, x, y) >= 1.f) {
        ++outside;
        ASSERT_EQ(test::maxChannelDiff(plain, lensed, x, y), 0) << x << "," << y;
      } else if (test::maxChannelDiff(plain, lensed, x, y) > 8) {
        ++changedInside;
      }
    }
  EXPECT_GT(outside, 8000);
  EXPECT_GT(changedInside, 500);
  RenderView zero = o.view;
  zero.lens->progress = 0.f;
  EXPECT_EQ(renderCpu(o.scene.withTarget, zero).pixels, plain.pixels);
}

// Invariant 1 on a searched path: outside the lens nothing changes.
TEST(LensInvariantsOnAutoPaths, OutsideASearchedLensNothingChanges) {
  const Volume v = platesScene({{18.f, Hole{34, 24, 3.5f}}});
  RenderView view = test::frontView(48.f, 144.f, 128, 128, 30.f);
  view.transferFunction = opaqueAbove(0.4f);
  view.shading.enabled = 1;
  const LensPath path = chooseLensPath(v, nullptr, view.transferFunction, requestFrom(view.camera.eye, kTarget));
  ASSERT_EQ(path.kind, LensPathKind::kSearched);
  LensSettings lens;
  const CameraFrame camera = makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up, view.camera.fovYDegrees,
                                             view.width, view.height);
  ASSERT_TRUE(projectToScreen(camera, kTarget, lens.centerPx));
  lens.radiusPx = 36.f;
  lens.target = kTarget;
  lens.path = path.waypoints;
  view.lens = lens;
  view.lens = resolveLens(v, view).settings;
  RenderView plainView = view;
  plainView.lens.reset();
  const ImageRgba8 plain = renderCpu(v, plainView), lensed = renderCpu(v, view);
  int outside = 0;
  for (int y = 0; y < plain.height; ++y)
    for (int x = 0; x < plain.width; ++x) {
      if (lensRadiusOf(*view.lens, x, y) < 1.f) continue;
      ++outside;
      ASSERT_EQ(test::maxChannelDiff(plain, lensed, x, y), 0) << x << "," << y;
    }
  EXPECT_GT(outside, 8000);
  // Inside, the lens shows the target, which the plate hides without it: the centre pixel differs.
  const int cx = static_cast<int>(lens.centerPx.x), cy = static_cast<int>(lens.centerPx.y);
  EXPECT_GT(test::maxChannelDiff(plain, lensed, cx, cy), 8);
}

// Invariant 6 with a bent centre line: no seam at the border for a smooth volume.
TEST(LensInvariantsOnAutoPaths, NoSeamAtTheBorderOfABentLens) {
  const Volume volume = makeFieldVolume(48, [](Vec3f p) {
    return 0.5f + 0.35f * std::sin(p.x / 6.f) * std::cos(p.z / 8.f) * std::cos(p.y / 11.f);
  });
  RenderView view = test::frontView(48.f, 130.f, 160, 160, 30.f);
  view.transferFunction = {{{0.f, Vec4f{0, 0, 0, 0}}, {1.f, Vec4f{1, 0.8f, 0.6f, 0.15f}}}};
  const ImageRgba8 plain = renderCpu(volume, view);
  int plainMax = 0;
  for (int y = 0; y + 1 < 160; ++y)
    for (int x = 0; x + 1 < 160; ++x)
      for (int c = 0; c < 3; ++c) {
        plainMax = std::max({plainMax, std::abs(plain.at(x, y)[c] - plain.at(x + 1, y)[c]),
                             std::abs(plain.at(x, y)[c] - plain.at(x, y + 1)[c])});
      }
  LensSettings lens;
  lens.centerPx = {80, 80};
  lens.radiusPx = 50.f;
  lens.target = Vec3f{24, 24, 24};
  lens.standoffMm = 6.f;
  lens.fovDegrees = 120.f;
  lens.path = {Vec3f{30, 4, 20}, Vec3f{20, 14, 27}};
  view.lens = lens;
  const ImageRgba8 lensed = renderCpu(volume, view);
  int borderMax = 0, pairs = 0;
  auto consider = [&](int x0, int y0, int x1, int y1) {
    if ((lensRadiusOf(lens, x0, y0) < 1.f) == (lensRadiusOf(lens, x1, y1) < 1.f)) return;
    ++pairs;
    for (int c = 0; c < 3; ++c) borderMax = std::max(borderMax, std::abs(lensed.at(x0, y0)[c] - lensed.at(x1, y1)[c]));
  };
  for (int y = 0; y + 1 < 160; ++y)
    for (int x = 0; x + 1 < 160; ++x) {
      consider(x, y, x + 1, y);
      consider(x, y, x, y + 1);
    }
  EXPECT_GT(pairs, 200);
  EXPECT_LE(borderMax, plainMax + 1);
}

// Invariant 5 on a bent path: the transmittance of a homogeneous slab follows the length the path covers.
TEST(LensInvariantsOnAutoPaths, OpacityCorrectionOnAPathWithWaypoints) {
  const float alpha = 0.03f;
  const Volume volume = makeFieldVolume(40, [](Vec3f) { return 0.5f; });
  RenderView view = test::frontView(40.f, 120.f, 128, 128, 30.f);
  view.transferFunction = test::constantTransferFunction(Vec4f{1, 1, 1, alpha});
  view.stepVoxels = 0.1f;
  LensSettings lens;
  lens.centerPx = {64, 64};
  lens.radiusPx = 50.f;
  lens.target = Vec3f{20, 24, 20};
  lens.standoffMm = 4.f;
  lens.fovDegrees = 120.f;
  lens.attraction = 0.6f;
  lens.falloff = kFalloffQuadratic;
  lens.path = {Vec3f{26, 6, 20}, Vec3f{16, 14, 23}};
  view.lens = lens;
  const ImageRgba8 img = renderCpu(volume, view);
  const PreparedFrame frame = prepareFrame(volume, nullptr, view);
  int detectable = 0;
  for (float r : {0.f, 0.3f, 0.5f, 0.7f, 0.85f}) {
    const int x = static_cast<int>(64.f + r * 50.f), y = 64;
    RayPath path;
    ASSERT_TRUE(computeRayPath(frame.params, static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, path));
    float covered = 0.f, travelled = 0.f;
    for (int i = 0; i < path.count; ++i) {
      const RaySegment s = pathSegment(frame.params.lens, path, i);
      const SlabHit h = intersectBox(s.origin, s.velocity, Vec3f{0, 0, 0}, frame.params.boxMax);
      const float lo = std::max(s.sBegin, h.tNear), hi = std::min(s.sEnd, h.tFar);
      if (hi > lo) {
        covered += length(s.velocity) * (hi - lo);
        travelled += hi - lo;
      }
    }
    const float expected = 1.f - std::pow(1.f - alpha, covered);
    const float uncorrected = 1.f - std::pow(1.f - alpha, travelled);
    const float tolerance = std::log(1.f / (1.f - alpha)) * view.stepVoxels * (1.f - expected) + 1.5f / 255.f;
    EXPECT_NEAR(img.at(x, y)[0] / 255.f, expected, tolerance) << "r = " << r;
    if (std::fabs(uncorrected - expected) > 2.f * tolerance) ++detectable;
  }
  EXPECT_GE(detectable, 2);
}

// A fade that starts from the straight axis shows, at its start, the lens as it was.
TEST(LensPathBlend, TheLensDoesNotJumpWhenAFadeStarts) {
  const OrbitedLens o = orbitedLens(15.f);
  ASSERT_EQ(o.path.kind, LensPathKind::kThroughGap);
  RenderView straight = o.view, fading = o.view;
  straight.lens->path.clear();
  fading.lens->path = blendLensPaths(o.view.camera.eye, *o.view.lens->target, {}, o.path.waypoints, 0.02f);
  const ImageRgba8 a = renderCpu(o.scene.withTarget, straight), b = renderCpu(o.scene.withTarget, fading);
  int visiblyDifferent = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x)
      if (test::maxChannelDiff(a, b, x, y) > 8) ++visiblyDifferent;
  EXPECT_LT(visiblyDifferent, a.width * a.height / 200);
  // While the whole fade shows the target well past its start.
  const ImageRgba8 end = renderCpu(o.scene.withTarget, o.view);
  int changed = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x)
      if (test::maxChannelDiff(a, end, x, y) > 8) ++changed;
  EXPECT_GT(changed, 500);
}

// The measure of docs/lens.md: after a pick on the target's visible part, at every 5 degrees of a 20 degree orbit
// in yaw and in pitch the lens shows at least 85 % of the target with the automatic path. A small version of
// bench/lens (64^3 scenes, 128^2 images); each scene kind seen from the side, from above and at an angle, with
// one to three layers of occluders.
TEST(LensPathOrbit, TheAutomaticPathKeepsTheTargetInView) {
  constexpr float kMinShare = 0.85f;
  const std::vector<Vec3f> views{{0.f, -1.f, 0.f}, {0.f, 0.f, 1.f}, normalize(Vec3f{1.f, -1.f, 0.7f})};
  const GapSceneKind kinds[] = {GapSceneKind::kCylindersAroundStar, GapSceneKind::kSphereLayers,
                                GapSceneKind::kBottlesAroundBlade};
  GapOrbitSettings settings;
  settings.straightToo = false;
  int configuration = 0;
  for (GapSceneKind kind : kinds)
    for (const Vec3f& view : views) {
      GapSceneSpec spec;
      spec.kind = kind;
      spec.viewDirection = view;
      spec.layers = 1 + configuration++ % 3;
      const GapScene scene = makeGapScene(spec);
      const GapOrbitResult orbit = measureGapOrbit(scene, settings);
      ASSERT_TRUE(orbit.gap.found) << gapSceneKindName(kind);
      for (const GapOrbitStep& step : orbit.steps) {
        EXPECT_GE(step.autoShare, kMinShare) << gapSceneKindName(kind) << " layers " << spec.layers << " view ("
                                             << view.x << "," << view.y << "," << view.z << ") yaw "
                                             << step.yawDegrees << " pitch " << step.pitchDegrees << " path "
                                             << lensPathKindName(step.kind);
      }
      // The straight axis loses the target on the way: the test could fail.
      const float straight = lensVisibleShare(scene, gapOrbitView(scene, settings, orbit.targetMm, 20.f, 0.f, {})).share;
      EXPECT_LT(straight, 0.5f) << gapSceneKindName(kind) << " layers " << spec.layers;
    }
}

}  // namespace
}  // namespace unveil
