// The threat library and its rasteriser: shape distances with known answers, every model centred and of its
// documented size, coverage that adds up to the shape's volume in any pose, and uniformly drawn rotations that are
// rotations.
#include <gtest/gtest.h>

#include <cmath>

#include "render/tip/threat_model.h"
#include "render/tip/threat_raster.h"
#include "tests/tip/tip_test_util.h"

namespace unveil {
namespace {

MaterialCalibration packCalibration() { return *calibrationFromProvenance(test::packScaleVolume({4, 4, 4}, 1.f)); }

TEST(ThreatShapes, DistancesWithKnownAnswers) {
  const ThreatShape box = boxShape({0, 0, 0}, {10, 5, 2});
  EXPECT_FLOAT_EQ(shapeDistance(box, {0, 0, 0}), -2.f);
  EXPECT_FLOAT_EQ(shapeDistance(box, {13, 0, 0}), 3.f);
  EXPECT_FLOAT_EQ(shapeDistance(box, {13, 9, 0}), 5.f);  // 3-4-5 from the edge
  const ThreatShape cylinder = cylinderShape({0, 0, -10}, {0, 0, 10}, 4.f);
  EXPECT_FLOAT_EQ(shapeDistance(cylinder, {0, 0, 0}), -4.f);
  EXPECT_FLOAT_EQ(shapeDistance(cylinder, {7, 0, 0}), 3.f);
  EXPECT_FLOAT_EQ(shapeDistance(cylinder, {0, 0, 12}), 2.f);
  const ThreatShape tube = tubeShape({-10, 0, 0}, {10, 0, 0}, 5.f, 1.f);
  EXPECT_FLOAT_EQ(shapeDistance(tube, {0, 0, 0}), 4.f);     // on the axis: 4 mm to the inner wall
  EXPECT_FLOAT_EQ(shapeDistance(tube, {0, 4.5f, 0}), -0.5f);  // in the middle of the wall
  const ThreatShape square = prismShape({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}, 2.f);
  EXPECT_FLOAT_EQ(shapeDistance(square, {0, 0, 0}), -1.f);
  EXPECT_FLOAT_EQ(shapeDistance(square, {3, 0, 0}), 2.f);
  EXPECT_FLOAT_EQ(shapeDistance(square, {0, 0, 4}), 3.f);
  ThreatShape shell = boxShape({0, 0, 0}, {10, 10, 10});
  shell.shellMm = 2.f;
  EXPECT_FLOAT_EQ(shapeDistance(shell, {0, 0, 0}), 8.f);
  EXPECT_FLOAT_EQ(shapeDistance(shell, {9, 0, 0}), -1.f);
  const ThreatShape cone = coneShape({0, 0, 0}, {0, 0, 10}, 5.f, 5.f);  // a cone of equal radii is a cylinder
  EXPECT_NEAR(shapeDistance(cone, {8, 0, 5}), 3.f, 1e-5f);
}

TEST(ThreatLibrary, EveryModelIsCentredAndOfItsDocumentedSize) {
  ASSERT_EQ(threatLibrary().size(), 6u);
  for (const ThreatModel& m : threatLibrary()) {
    const Vec3f c = (m.boundsMinMm + m.boundsMaxMm) * 0.5f;
    EXPECT_NEAR(length(c), 0.f, 1e-3f) << m.name;
    EXPECT_FALSE(m.description.empty());
    EXPECT_FALSE(m.sizeSource.empty());
    EXPECT_EQ(findThreat(m.name), &m);
    const auto materials = m.materials();
    EXPECT_NE(std::find(materials.begin(), materials.end(), m.primary), materials.end()) << m.name;
  }
  EXPECT_EQ(findThreat("unicorn"), nullptr);
  // Sizes along their long axes, as described.
  EXPECT_NEAR(findThreat("shuriken")->sizeMm().x, 100.f, 0.5f);
  EXPECT_NEAR(findThreat("kitchen-knife")->sizeMm().x, 328.f, 0.5f);   // 200 mm blade, 8 mm bolster, 120 mm handle
  EXPECT_NEAR(findThreat("ceramic-knife")->sizeMm().x, 265.f, 0.5f);   // 150 mm blade, 115 mm handle
  EXPECT_NEAR(findThreat("handgun")->sizeMm().x, 204.f, 1.f);          // Glock 17 class: about 202 mm
  EXPECT_NEAR(findThreat("handgun")->sizeMm().z, 139.f, 1.f);          // 139 mm with the magazine
  EXPECT_NEAR(findThreat("pipe-bomb")->sizeMm().x, 251.6f, 0.5f);      // 220 mm pipe in two 30 mm caps, wires
  EXPECT_NEAR(findThreat("bottle")->sizeMm().z, 301.f, 0.5f);
  EXPECT_NEAR(findThreat("bottle")->sizeMm().x, 76.f, 0.5f);
  const auto gun = findThreat("handgun")->materials();
  EXPECT_NE(std::find(gun.begin(), gun.end(), Material::kPlastic), gun.end());
  EXPECT_NE(std::find(gun.begin(), gun.end(), Material::kCopper), gun.end());
  const auto knife = findThreat("ceramic-knife")->materials();
  EXPECT_EQ(std::find(knife.begin(), knife.end(), Material::kSteel), knife.end());  // no metal at all
}

TEST(ThreatRaster, RotationsAreProperAndUniformlySpread) {
  Vec3f meanZ{0, 0, 0};
  constexpr int kDraws = 4000;
  for (int i = 0; i < kDraws; ++i) {
    // Three low-discrepancy sequences (fractional parts of multiples of irrational numbers).
    const double n = static_cast<double>(i) + 0.5;
    const float u1 = static_cast<float>(std::fmod(n * 0.6180339887, 1.0)), u2 = static_cast<float>(std::fmod(n * 0.4142135624, 1.0)),
                u3 = static_cast<float>(std::fmod(n * 0.7320508076, 1.0));
    const ThreatPose p = uniformRotation(u1, u2, u3);
    EXPECT_NEAR(length(p.axisX), 1.f, 1e-5f);
    EXPECT_NEAR(dot(p.axisX, p.axisY), 0.f, 1e-5f);
    EXPECT_NEAR(dot(cross(p.axisX, p.axisY), p.axisZ), 1.f, 1e-5f);  // right-handed, no reflection
    meanZ += p.axisZ;
  }
  // A uniform rotation sends the z axis anywhere on the sphere: the mean direction is near zero.
  EXPECT_LT(length(meanZ / static_cast<float>(kDraws)), 0.05f);
}

TEST(ThreatRaster, CoverageAddsUpToTheVolumeInAnyPose) {
  ThreatModel cube;
  cube.name = "cube";
  cube.primary = Material::kSteel;
  cube.parts.push_back({"cube", Material::kSteel, boxShape({0, 0, 0}, {10, 6, 4})});
  finishThreatModel(cube);
  const MaterialCalibration c = packCalibration();
  const float expected = 20.f * 12.f * 8.f;  // mm^3 at 1 mm voxels
  for (int k = 0; k < 4; ++k) {
    const float f = static_cast<float>(k);
    ThreatPose pose = k == 0 ? ThreatPose{} : uniformRotation(0.2f * f, 0.37f * f, 0.61f * f);
    pose.centerMm = {50.3f, 40.1f, 30.7f};
    const RasterizedThreat r = rasterizeThreat(cube, pose, {1, 1, 1}, c);
    double sum = 0.0;
    for (float cov : r.coverage) sum += cov;
    EXPECT_NEAR(sum, expected, 0.03 * expected) << "pose " << k;
    // Every voxel with coverage holds steel's value.
    for (std::size_t i = 0; i < r.values.size(); ++i) {
      if (r.coverage[i] > 0.f) {
        ASSERT_FLOAT_EQ(r.values[i], c.value(Material::kSteel));
      }
    }
    EXPECT_NEAR(length(r.sphereCenterMm - pose.centerMm), 0.f, 1.0f);
    EXPECT_NEAR(r.sphereRadiusMm, std::sqrt(10.f * 10.f + 6.f * 6.f + 4.f * 4.f), 2.5f);
  }
  // Half-voxel steps: at 0.5 mm the same box has eight times the voxels and the same volume.
  const RasterizedThreat fine = rasterizeThreat(cube, ThreatPose{{20, 20, 20}}, {0.5f, 0.5f, 0.5f}, c);
  double sum = 0.0;
  for (float cov : fine.coverage) sum += cov;
  EXPECT_NEAR(sum * 0.125, expected, 0.02 * expected);
}

TEST(ThreatRaster, LaterPartsPaintOverEarlierOnesAndAirCarves) {
  ThreatModel m;
  m.name = "layers";
  m.parts.push_back({"big", Material::kPlastic, boxShape({0, 0, 0}, {10, 10, 10})});
  m.parts.push_back({"core", Material::kSteel, boxShape({0, 0, 0}, {3, 3, 3})});
  m.parts.push_back({"hole", Material::kAir, cylinderShape({0, 0, -20}, {0, 0, 20}, 1.5f)});
  finishThreatModel(m);
  const MaterialCalibration c = packCalibration();
  const RasterizedThreat r = rasterizeThreat(m, ThreatPose{{30, 30, 30}}, {1, 1, 1}, c);
  auto at = [&](float x, float y, float z, float& value, float& coverage) {
    const int ix = static_cast<int>(std::floor(x)) - r.originVoxel.x, iy = static_cast<int>(std::floor(y)) - r.originVoxel.y,
              iz = static_cast<int>(std::floor(z)) - r.originVoxel.z;
    value = r.values[r.index(ix, iy, iz)];
    coverage = r.coverage[r.index(ix, iy, iz)];
  };
  float v = 0, cov = 0;
  at(30 + 7, 30, 30, v, cov);  // plastic only
  EXPECT_FLOAT_EQ(v, c.value(Material::kPlastic));
  EXPECT_FLOAT_EQ(cov, 1.f);
  at(30 + 2, 30 + 2, 30, v, cov);  // the steel core over the plastic
  EXPECT_FLOAT_EQ(v, c.value(Material::kSteel));
  EXPECT_FLOAT_EQ(cov, 1.f);
  at(30, 30, 30 + 8, v, cov);  // inside the hole
  EXPECT_FLOAT_EQ(cov, 0.f);
}

TEST(ThreatRaster, EveryLibraryModelRasterisesWithSolidVoxelsOfItsMaterials) {
  const MaterialCalibration c = packCalibration();
  for (const ThreatModel& m : threatLibrary()) {
    const RasterizedThreat r = rasterizeThreat(m, ThreatPose{{200, 200, 200}}, {2, 2, 2}, c);
    EXPECT_GT(r.solidVoxels, 50u) << m.name;
    const Vec3f size = m.sizeMm();
    // It bounds the threat (half its longest side at least) and is no larger than its box's (plus the smoothed edge).
    EXPECT_LE(r.sphereRadiusMm, 0.5f * length(size) + 4.f) << m.name;
    EXPECT_GE(r.sphereRadiusMm, 0.5f * std::max(size.x, std::max(size.y, size.z))) << m.name;
  }
}

TEST(ThreatRaster, AnOversizedBoxIsRefused) {
  EXPECT_THROW(rasterizeThreat(*findThreat("bottle"), ThreatPose{}, {0.05f, 0.05f, 0.05f}, packCalibration()), TipError);
}

}  // namespace
}  // namespace unveil
