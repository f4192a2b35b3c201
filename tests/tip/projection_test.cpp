// Placement: a projected threat lies inside the suitcase, overlaps no solid item, touches the contents, prefers the
// far side of an item of its own density from the viewer, is the same for the same seed, never changes the bag,
// scores a mark by its distance to the threat's own voxels, and is refused where there is no room.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "render/pack/bag_packer.h"
#include "render/tip/projection.h"
#include "render/tip/tip_composite.h"
#include "tests/tip/tip_test_util.h"

namespace unveil {
namespace {

MaterialCalibration calibrationOf(const Volume& v) { return *calibrationFromProvenance(v); }

float at(const Volume& v, int x, int y, int z) { return v.rawAt(x, y, z); }

// Every voxel the projection covers by half or more: inside the interior box, and over no solid item.
void expectPlausible(const Volume& bag, const Projection& p, Vec3f interiorLo, Vec3f interiorHi) {
  const MaterialCalibration c = calibrationOf(bag);
  const Vec3f s = bag.spacingMm();
  std::size_t solid = 0, overlapping = 0;
  for (int z = 0; z < p.sizeVoxels.z; ++z)
    for (int y = 0; y < p.sizeVoxels.y; ++y)
      for (int x = 0; x < p.sizeVoxels.x; ++x) {
        const std::size_t i = (static_cast<std::size_t>(z) * p.sizeVoxels.y + y) * p.sizeVoxels.x + x;
        if (p.coverage[i] < 128) continue;
        ++solid;
        const int gx = p.originVoxel.x + x, gy = p.originVoxel.y + y, gz = p.originVoxel.z + z;
        const Vec3f centre{(static_cast<float>(gx) + 0.5f) * s.x, (static_cast<float>(gy) + 0.5f) * s.y,
                           (static_cast<float>(gz) + 0.5f) * s.z};
        ASSERT_GE(centre.x, interiorLo.x);
        ASSERT_GE(centre.y, interiorLo.y);
        ASSERT_GE(centre.z, interiorLo.z);
        ASSERT_LE(centre.x, interiorHi.x);
        ASSERT_LE(centre.y, interiorHi.y);
        ASSERT_LE(centre.z, interiorHi.z);
        if (at(bag, gx, gy, gz) >= c.solidThreshold()) ++overlapping;
        // The sphere holds every solid voxel.
        ASSERT_LE(length(centre - p.sphereCenterMm), p.sphereRadiusMm + 1e-3f);
      }
  EXPECT_GT(solid, 0u);
  EXPECT_LE(static_cast<double>(overlapping), ProjectionOptions::kMaxSolidOverlapShare * static_cast<double>(solid) + 1.0);
  EXPECT_GE(p.contactShare, ProjectionOptions::kMinContactShare);
}

TEST(Projection, LiesInsideTheSuitcaseOnItsContentsWithoutOverlap) {
  // 384 mm across at 3 mm voxels: room for the 328 mm knife.
  Volume bag = test::shelfBag(128, 3.f, false);
  bag.provenance.metadata.push_back({std::string(kPackSuitcaseKey), "[2, 2, 2] - [382, 382, 382] mm, wall 3 mm"});
  const std::uint64_t before = test::volumeHash(bag);
  const Projection p = projectThreat(bag, calibrationOf(bag), *findThreat("kitchen-knife"), 7);
  EXPECT_EQ(test::volumeHash(bag), before);  // the bag itself is never modified
  expectPlausible(bag, p, {5, 5, 5}, {379, 379, 379});
  EXPECT_EQ(p.threatName, "kitchen-knife");
  EXPECT_EQ(p.primary, Material::kSteel);
  EXPECT_FLOAT_EQ(p.primaryValue, 0.92f * kBagValueScale);
  EXPECT_GT(p.candidatesValid, 0);
  // Dropped onto the clothes: its lowest solid voxel sits just above the fabric's top (z = 96 mm), or among them.
  int lowest = 1 << 30;
  for (int z = 0; z < p.sizeVoxels.z && lowest == 1 << 30; ++z)
    for (int i = 0; i < p.sizeVoxels.x * p.sizeVoxels.y; ++i) {
      if (p.coverage[static_cast<std::size_t>(z) * p.sizeVoxels.x * p.sizeVoxels.y + i] >= 128) {
        lowest = p.originVoxel.z + z;
        break;
      }
    }
  EXPECT_LE((static_cast<float>(lowest) + 0.5f) * 3.f, 96.f + 4.5f);
}

TEST(Projection, WithoutARecordedSuitcaseTheContentsEncloseIt) {
  const Volume bag = test::shelfBag(80, 2.f, false);
  const Projection p = projectThreat(bag, calibrationOf(bag), *findThreat("shuriken"), 3);
  // The shell's inner faces (5 mm) bound the enclosed region.
  expectPlausible(bag, p, {5, 5, 5}, {155, 155, 155});
}

TEST(Projection, PrefersHidingBehindItsOwnDensity) {
  // A ceramic screen stands across the bag; the viewer looks from -y and above. The ceramic shuriken should end up
  // behind it (larger y), mostly hidden by it, with a part still clear of it.
  const Volume bag = test::shelfBag(100, 2.f, true);
  const MaterialCalibration c = calibrationOf(bag);
  const Projection p = projectThreat(bag, c, *findThreat("shuriken"), 11);
  EXPECT_GT(p.sphereCenterMm.y, 0.35f * 200.f + 10.f);
  EXPECT_GT(p.hiddenShare, 0.3f);
  EXPECT_GE(1.f - p.occludedShare, ProjectionOptions::kMinVisibleShare);
  // The same threat placed in front of the screen, by hand, hides nothing behind it.
  ThreatPose front;
  front.centerMm = {100, 40, 70};
  const Projection exposed = projectThreatAt(bag, c, *findThreat("shuriken"), front);
  EXPECT_LT(exposed.hiddenShare, 0.05f);
}

TEST(Projection, TheSameSeedGivesTheSameProjection) {
  const Volume bag = test::shelfBag(110, 3.f, true);
  const MaterialCalibration c = calibrationOf(bag);
  const Projection a = projectThreat(bag, c, *findThreat("ceramic-knife"), 5);
  const Projection b = projectThreat(bag, c, *findThreat("ceramic-knife"), 5);
  EXPECT_EQ(a.originVoxel.x, b.originVoxel.x);
  EXPECT_EQ(a.originVoxel.y, b.originVoxel.y);
  EXPECT_EQ(a.originVoxel.z, b.originVoxel.z);
  EXPECT_EQ(a.values, b.values);
  EXPECT_EQ(a.coverage, b.coverage);
  const Projection other = projectThreat(bag, c, *findThreat("ceramic-knife"), 6);
  EXPECT_FALSE(other.coverage == a.coverage && other.originVoxel.x == a.originVoxel.x &&
               other.originVoxel.y == a.originVoxel.y && other.originVoxel.z == a.originVoxel.z);
}

TEST(Projection, AFullBagIsRefused) {
  Volume bag = test::packScaleVolume({40, 40, 40}, 2.f);
  BagWriter w(bag);
  paintBox(w, {0, 0, 0}, {80, 80, 80}, DemoMaterials::kPaper);
  try {
    projectThreat(bag, calibrationOf(bag), *findThreat("handgun"), 1);
    FAIL() << "expected a TipError";
  } catch (const TipError& e) {
    EXPECT_NE(std::string(e.what()).find("found no place for 'handgun'"), std::string::npos) << e.what();
  }
  // And a threat larger than the bag.
  const Volume tiny = test::shelfBag(20, 2.f, false);
  EXPECT_THROW(projectThreat(tiny, calibrationOf(tiny), *findThreat("bottle"), 1), TipError);
}

// Centres of the projection's solid voxels (coverage >= 1/2), bag mm: what a hit is measured against.
std::vector<Vec3f> solidCentres(const Projection& p) {
  std::vector<Vec3f> out;
  const Vec3f s = p.bagSpacingMm;
  for (int z = 0; z < p.sizeVoxels.z; ++z)
    for (int y = 0; y < p.sizeVoxels.y; ++y)
      for (int x = 0; x < p.sizeVoxels.x; ++x) {
        if (p.coverage[(static_cast<std::size_t>(z) * p.sizeVoxels.y + y) * p.sizeVoxels.x + x] < 128) continue;
        out.push_back({(static_cast<float>(p.originVoxel.x + x) + 0.5f) * s.x, (static_cast<float>(p.originVoxel.y + y) + 0.5f) * s.y,
                       (static_cast<float>(p.originVoxel.z + z) + 0.5f) * s.z});
      }
  return out;
}

float nearestOf(const std::vector<Vec3f>& points, Vec3f q) {
  float best = 1e30f;
  for (const Vec3f& v : points) best = std::min(best, length(v - q));
  return best;
}

// Deterministic points in the threat's bounding sphere grown by the margin.
std::vector<Vec3f> pointsAround(const Projection& p, int count) {
  std::vector<Vec3f> out;
  std::uint32_t state = 12345u;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return static_cast<float>(state >> 8) / 16777216.f * 2.f - 1.f;
  };
  const float r = p.sphereRadiusMm + Projection::kHitMarginMm + 10.f;
  while (static_cast<int>(out.size()) < count) {
    const Vec3f d{next(), next(), next()};
    if (dot(d, d) <= 1.f) out.push_back(p.sphereCenterMm + d * r);
  }
  return out;
}

TEST(Projection, AHitIsAMarkWithinTwentyMillimetresOfTheThreatsOwnVoxels) {
  Volume bag = test::shelfBag(128, 3.f, false);
  bag.provenance.metadata.push_back({std::string(kPackSuitcaseKey), "[2, 2, 2] - [382, 382, 382] mm, wall 3 mm"});
  const Projection p = projectThreat(bag, calibrationOf(bag), *findThreat("kitchen-knife"), 7);
  const std::vector<Vec3f> solid = solidCentres(p);
  ASSERT_FALSE(solid.empty());
  EXPECT_EQ(p.solidVoxels, solid.size());
  // Few enough voxels to keep each: distances are exact.
  ASSERT_EQ(p.solidBlockVoxels, 1);
  EXPECT_EQ(p.solidBlocks.size(), solid.size());
  // The anchor is one of the knife's voxels.
  EXPECT_LT(nearestOf(solid, p.anchorMm), 1e-3f);
  // 120 mm across the blade's flat side from the knife's middle: inside its bounding sphere, 100 mm or more from
  // every voxel of it. A miss now (it was a hit with the sphere plus 20 mm).
  const Vec3f across = p.anchorMm + p.pose.axisY * 120.f;
  ASSERT_LT(length(across - p.sphereCenterMm), p.sphereRadiusMm) << "the test point should lie in the sphere";
  EXPECT_GE(nearestOf(solid, across), 100.f);
  EXPECT_NEAR(distanceToThreat(p, across), nearestOf(solid, across), 1e-3f);
  EXPECT_FALSE(isHit(p, across));
  // 15 mm from a voxel of the blade's tip end (the farthest along the knife): a hit.
  Vec3f tip = solid.front();
  for (const Vec3f& v : solid) {
    if (dot(v - p.pose.centerMm, p.pose.axisX) > dot(tip - p.pose.centerMm, p.pose.axisX)) tip = v;
  }
  EXPECT_TRUE(isHit(p, tip + p.pose.axisY * 15.f));
  EXPECT_TRUE(isHit(p, tip));
  // Everywhere around it: a hit exactly where the nearest voxel is within 20 mm.
  int hits = 0, misses = 0;
  for (const Vec3f& q : pointsAround(p, 400)) {
    const float d = nearestOf(solid, q);
    if (std::fabs(d - Projection::kHitMarginMm) < 1e-2f) continue;  // rounding at the margin itself
    EXPECT_EQ(isHit(p, q), d <= Projection::kHitMarginMm) << "at " << d << " mm";
    (d <= Projection::kHitMarginMm ? hits : misses) += 1;
  }
  EXPECT_GT(hits, 0);
  EXPECT_GT(misses, 0);
  // The outline's corners are the model's box under the pose: the long side 328 mm along the pose's x axis.
  EXPECT_NEAR(length(p.outlineMm[1] - p.outlineMm[0]), findThreat("kitchen-knife")->sizeMm().x, 1e-2f);
  EXPECT_NEAR(dot(normalize(p.outlineMm[1] - p.outlineMm[0]), p.pose.axisX), 1.f, 1e-4f);
}

TEST(Projection, AThreatOfManyVoxelsKeepsBoundedBlocksThatMissNoHit) {
  // A filled bottle at 1.5 mm voxels: far more solid voxels than blocks kept.
  Volume bag = test::shelfBag(240, 1.5f, false);
  ThreatPose pose = uniformRotation(0.3f, 0.6f, 0.1f);
  pose.centerMm = {180, 180, 200};
  const Projection p = projectThreatAt(bag, calibrationOf(bag), *findThreat("bottle"), pose);
  const std::vector<Vec3f> solid = solidCentres(p);
  ASSERT_GT(solid.size(), Projection::kMaxSolidBlocks);
  EXPECT_LE(p.solidBlocks.size(), Projection::kMaxSolidBlocks);
  ASSERT_GT(p.solidBlockVoxels, 1);
  const float diagonalMm = std::sqrt(3.f) * static_cast<float>(p.solidBlockVoxels) * 1.5f;
  for (const Vec3f& q : pointsAround(p, 300)) {
    const float d = nearestOf(solid, q);
    const float measured = distanceToThreat(p, q);
    // Never farther than the voxels are; short of them by at most a block's diagonal.
    EXPECT_LE(measured, d + 1e-3f);
    EXPECT_GE(measured, d - diagonalMm);
    if (d <= Projection::kHitMarginMm) {
      EXPECT_TRUE(isHit(p, q)) << "at " << d << " mm";
    } else if (d > Projection::kHitMarginMm + diagonalMm) {
      EXPECT_FALSE(isHit(p, q)) << "at " << d << " mm";
    }
  }
}

TEST(Projection, TheDigestFollowsTheCompositedVoxels) {
  const Volume bag = test::shelfBag(110, 3.f, true);
  const MaterialCalibration c = calibrationOf(bag);
  const Projection a = projectThreat(bag, c, *findThreat("ceramic-knife"), 5);
  EXPECT_EQ(projectionDigest(a), projectionDigest(projectThreat(bag, c, *findThreat("ceramic-knife"), 5)));
  EXPECT_EQ(projectionDigest(a).size(), 16u);
  Projection changed = a;
  changed.coverage[changed.coverage.size() / 2] ^= 1;
  EXPECT_NE(projectionDigest(changed), projectionDigest(a));
  changed = a;
  changed.originVoxel.x += 1;
  EXPECT_NE(projectionDigest(changed), projectionDigest(a));
}

TEST(Projection, ThreatValuesAreTheBagsOwnForEachMaterial) {
  const Volume bag = test::shelfBag(80, 2.f, false);
  const MaterialCalibration c = calibrationOf(bag);
  const Projection p = projectThreat(bag, c, *findThreat("shuriken"), 4);
  // Fully covered shuriken voxels hold exactly the bag's ceramic.
  std::size_t full = 0;
  for (std::size_t i = 0; i < p.values.size(); ++i) {
    if (p.coverage[i] == 255) {
      ++full;
      ASSERT_FLOAT_EQ(p.values[i], 0.55f * kBagValueScale);
    }
  }
  EXPECT_GT(full, 100u);
  // Composited, those voxels read the bag's ceramic value.
  const Volume composite = compositeThreat(bag, p);
  for (int z = 0; z < p.sizeVoxels.z; ++z)
    for (int y = 0; y < p.sizeVoxels.y; ++y)
      for (int x = 0; x < p.sizeVoxels.x; ++x) {
        const std::size_t i = (static_cast<std::size_t>(z) * p.sizeVoxels.y + y) * p.sizeVoxels.x + x;
        if (p.coverage[i] == 255) {
          ASSERT_EQ(composite.rawAt(p.originVoxel.x + x, p.originVoxel.y + y, p.originVoxel.z + z), 33000.f);
        }
      }
}

// The GPU compositing test's bags: the layout is the same on every voxel type's scale, and so is the place found.
TEST(Projection, EveryVoxelTypeOfTheLayeredBagGivesTheSamePlace) {
  for (const char* name : {"shuriken", "handgun", "bottle"}) {
    std::optional<ThreatPose> first;
    for (const VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
      SCOPED_TRACE(std::string(voxelTypeName(type)) + " " + name);
      const Volume bag = test::layeredBagInType(type, test::kLayeredBagVoxels, test::kLayeredBagSpacingMm);
      const Projection p = projectThreat(bag, test::layeredBagCalibration(type), *findThreat(name), 21);
      EXPECT_GT(p.candidatesValid, 0);
      std::size_t partial = 0;
      for (const std::uint8_t cov : p.coverage) partial += (cov > 0 && cov < 255) ? 1 : 0;
      EXPECT_GT(partial, 0u) << "compositing tests need a blended edge";
      if (!first) {
        first = p.pose;
        continue;
      }
      for (const auto& [a, b] : {std::pair{p.pose.centerMm, first->centerMm}, std::pair{p.pose.axisX, first->axisX},
                                 std::pair{p.pose.axisZ, first->axisZ}}) {
        EXPECT_EQ(a.x, b.x);
        EXPECT_EQ(a.y, b.y);
        EXPECT_EQ(a.z, b.z);
      }
    }
  }
}

// A bag whose inside is shorter than the threat every way it can lie is refused, in every voxel type alike: the
// 301 mm bottle in the layered bag of 300 mm (290 mm inside its walls), above its clothes and beside its screen.
TEST(Projection, ABagShorterThanTheThreatIsRefusedInEveryVoxelType) {
  const ThreatModel& bottle = *findThreat("bottle");
  const float edgeMm = static_cast<float>(test::kLayeredBagVoxels) * 2.5f;
  ASSERT_GT(bottle.sizeMm().z, edgeMm - 10.f);
  for (const VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
    const Volume bag = test::layeredBagInType(type, test::kLayeredBagVoxels, 2.5f);
    EXPECT_THROW(projectThreat(bag, test::layeredBagCalibration(type), bottle, 21), TipError) << voxelTypeName(type);
  }
  // The same bag with room for it takes it.
  const Volume roomy = test::layeredBagInType(VoxelType::kUint8, test::kLayeredBagVoxels, test::kLayeredBagSpacingMm);
  ASSERT_LT(bottle.sizeMm().z, static_cast<float>(test::kLayeredBagVoxels) * test::kLayeredBagSpacingMm - 10.f);
  EXPECT_NO_THROW(projectThreat(roomy, test::layeredBagCalibration(VoxelType::kUint8), bottle, 21));
}

}  // namespace
}  // namespace unveil
