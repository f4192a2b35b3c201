// Picking (straight and through the lens) and the automatic lens values: standoff and field of view.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>

#include "render/lens/lens_auto.h"
#include "render/view/transfer_function_points.h"
#include "render_test_util.h"

namespace unveil {
namespace {

using test::constantTransferFunction;
using test::frontView;
using test::makeFieldVolume;

TEST(Pick, FindsWhereOpacityReachesTheThreshold) {
  const Volume volume = makeFieldVolume(32, [](Vec3f) { return 0.5f; });
  RenderView view = frontView(32.f, 80.f);
  view.transferFunction = constantTransferFunction(Vec4f{1, 1, 1, 0.05f});
  view.stepVoxels = 0.25f;
  const PreparedFrame frame = prepareFrame(volume, nullptr, view);
  const PickResult hit = pickAt(volume, frame, {48.f, 48.f});
  ASSERT_TRUE(hit.hit);
  const float expectedDepth = std::log(0.5f) / std::log(0.95f);  // from the front face y = 0
  EXPECT_NEAR(hit.point.y, expectedDepth, 0.3f);
  EXPECT_NEAR(hit.point.x, 16.f, 0.3f);
  EXPECT_FALSE(pickAt(volume, frame, {0.5f, 0.5f}).hit) << "the corner ray misses the box";
}

TEST(Pick, ThroughTheLensFollowsTheBentRay) {
  // The far half of a shell around the centre: seen through the lens, a pick lands on the fish-eye ray from pStop.
  const Volume volume = makeFieldVolume(48, [](Vec3f p) {
    const float r = length(p - Vec3f{24, 24, 24});
    return r > 14.f && r < 17.f && p.y > 24.f ? 1.f : 0.f;
  });
  RenderView view = frontView(48.f, 140.f, 128, 128, 30.f);
  view.transferFunction = test::stepTransferFunction(0.5f, Vec4f{1, 1, 1, 1});
  LensSettings lens;
  lens.centerPx = {64, 64};
  lens.radiusPx = 50.f;
  lens.target = Vec3f{24, 24, 24};
  lens.standoffMm = 4.f;
  lens.fovDegrees = 90.f;
  view.lens = lens;
  const PreparedFrame frame = prepareFrame(volume, nullptr, view);
  const float r = 0.4f;
  const PickResult hit = pickAt(volume, frame, {64.f + r * 50.f, 64.f});
  ASSERT_TRUE(hit.hit);
  const Vec3f pStop{24, 20, 24};
  const float angle = std::acos(dot(normalize(hit.point - pStop), Vec3f{0, 1, 0}));
  EXPECT_NEAR(degreesFromRadians(angle), r * 90.f / 2.f, 1.5f);
  EXPECT_GT(hit.point.x, 24.f) << "offset to the right on screen is to +x";
  EXPECT_GT(hit.point.y, 24.f) << "the far shell, behind the target";
}

TEST(LensResolve, PicksTheTargetAtTheLensCentreWhenNoneIsGiven) {
  const Volume volume = makeFieldVolume(32, [](Vec3f p) { return p.y > 20.f ? 1.f : 0.f; });
  RenderView view = frontView(32.f, 80.f);
  view.transferFunction = test::stepTransferFunction(0.5f, Vec4f{1, 1, 1, 1});
  LensSettings lens;
  lens.centerPx = {48, 48};
  lens.standoffMm = 5.f;
  view.lens = lens;
  const ResolvedLens resolved = resolveLens(volume, view);
  ASSERT_TRUE(resolved.settings.target.has_value());
  EXPECT_NEAR(resolved.settings.target->y, 20.f, 0.6f);
  EXPECT_FLOAT_EQ(*resolved.settings.standoffMm, 5.f);
  // Nothing under the centre: a clear error, not a lens aimed at nothing.
  view.lens->centerPx = {1, 1};
  EXPECT_THROW(resolveLens(volume, view), FrameError);
}

TEST(LensResolve, RadiusIsClampedAndTheDiskAngleComputed) {
  const Volume volume = makeFieldVolume(16, [](Vec3f) { return 1.f; });
  RenderView view = frontView(16.f, 50.f, 100, 80, 30.f);
  LensSettings lens;
  lens.centerPx = {50, 40};
  lens.target = Vec3f{8, 8, 8};
  lens.standoffMm = 2.f;
  lens.radiusPx = 500.f;
  view.lens = lens;
  ResolvedLens resolved = resolveLens(volume, view);
  EXPECT_FLOAT_EQ(resolved.radiusPx, 40.f);
  const float focal = 40.f / std::tan(radiansFromDegrees(15.f));
  EXPECT_NEAR(resolved.alpha0Degrees, degreesFromRadians(2.f * std::atan(40.f / focal)), 1e-3f);
  view.lens->radiusPx = 1.f;
  EXPECT_FLOAT_EQ(resolveLens(volume, view).radiusPx, 8.f);
}

// Target wall at y = 30; an occluding plate at y in [18, 20] with a hole of radius 4 on the axis.
Volume wallBehindHole(bool withOccluder) {
  return makeFieldVolume(48, [withOccluder](Vec3f p) {
    if (p.y > 30.f && p.y < 34.f) return 0.9f;
    const float rHole = std::sqrt((p.x - 24) * (p.x - 24) + (p.z - 24) * (p.z - 24));
    if (withOccluder && p.y > 18.f && p.y < 20.f && rHole > 4.f) return 0.5f;
    return 0.f;
  });
}

// The standoff tests' view: 128 x 128 from the front, matter from 0.3 opaque, and a 90-degree lens of radius 40 px
// at its middle with the standoff automatic; `target` empty: picked at the lens's centre.
RenderView standoffView(std::optional<Vec3f> target = std::nullopt) {
  RenderView view = frontView(48.f, 140.f, 128, 128, 30.f);
  view.transferFunction = test::stepTransferFunction(0.3f, Vec4f{1, 1, 1, 1});
  LensSettings lens;
  lens.centerPx = {64, 64};
  lens.radiusPx = 40.f;
  lens.fovDegrees = 90.f;
  lens.target = target;
  view.lens = lens;
  return view;
}

TEST(LensAuto, StandoffKeepsTheFishEyeConeClearOfOccluders) {
  const RenderView view = standoffView();  // target picked through the hole
  const ResolvedLens blocked = resolveLens(wallBehindHole(true), view);
  EXPECT_NEAR(blocked.settings.target->y, 30.f, 0.6f);
  // The cone (half-angle 45 deg) from apex y = 30 - d reaches radius d - 10 at the occluder's back face: it
  // must stay inside the hole, so d < 14; the nearer the better up to that bound.
  EXPECT_GT(*blocked.settings.standoffMm, 9.f);
  EXPECT_LT(*blocked.settings.standoffMm, 15.5f);
  const ResolvedLens open = resolveLens(wallBehindHole(false), view);
  EXPECT_GT(*open.settings.standoffMm, 25.f) << "nothing in front: as far back as the box allows";
}

// Target slab at y in [30, 34]; a wall of its own value at y in [20, 24] across the whole box, joined to it by a
// bridge at the box's edge, so that the grown region takes the wall in (as a bottle leaning on a flask's wall).
Volume wallJoinedToTarget() {
  return makeFieldVolume(48, [](Vec3f p) {
    if (p.y > 30.f && p.y < 34.f) return 0.9f;
    if (p.y > 20.f && p.y < 24.f) return 0.9f;
    if (p.x > 44.f && p.y > 20.f && p.y < 34.f) return 0.9f;
    return 0.f;
  });
}

TEST(LensAuto, TheStopPointLiesInFreeSpaceThoughTheRegionTakesInTheMatterInFront) {
  const Volume volume = wallJoinedToTarget();
  const RenderView view = standoffView(Vec3f{24.f, 30.5f, 24.f});  // on the slab's front, behind the wall
  const LensSettings& lens = *view.lens;
  const std::vector<Vec4f> lut = bakeTransferFunction(view.transferFunction);
  const Vec3f axis = normalize(*lens.target - view.camera.eye);
  const TargetRegion region = growTargetRegion(volume, lut, *lens.target, axis);
  ASSERT_TRUE(regionContainsVoxel(region, 24, 22, 24)) << "the wall is grown into the target's region";

  // Free space from the slab's front (y = 30) back to the wall's (y = 24), less the margin.
  const float free = freeAxisMm(volume, lut, *lens.target, axis, 100.f);
  EXPECT_GT(free, 3.f);
  EXPECT_LT(free, 6.5f) << "the wall at y = 24 ends the free space";
  EXPECT_NEAR(freeAxisMm(volume, lut, Vec3f{24.f, 30.5f, 24.f}, Vec3f{0, 1, 0}, 2.f), 2.f, 1e-4f)
      << "no matter within the bound: the bound";

  const ResolvedLens resolved = resolveLens(volume, view);
  const float standoff = *resolved.settings.standoffMm;
  EXPECT_GT(standoff, 0.f);
  EXPECT_LE(standoff, free + 1e-3f);
  // Every sample from the stop point to the target's front is clear: the fish-eye's eye is in free space.
  const Vec3f pStop = *lens.target - axis * standoff;
  for (float t = 0.f; t <= standoff - 1.f; t += 0.25f) {
    const Vec3f p = pStop + axis * t;
    const float value = volume.normalizedAt(static_cast<int>(p.x), static_cast<int>(p.y), static_cast<int>(p.z));
    EXPECT_LT(value, 0.3f) << "matter at " << p.x << ", " << p.y << ", " << p.z << " (standoff " << standoff << ")";
  }
  // Without the wall the stop point goes as far back as the box allows.
  const Volume open = makeFieldVolume(48, [](Vec3f p) { return p.y > 30.f && p.y < 34.f ? 0.9f : 0.f; });
  EXPECT_GT(*resolveLens(open, view).settings.standoffMm, 25.f);
}

// A block at x, z in (18, 30), y in (30, 34), and in front of it, touching its face, a plate of the same value
// across the whole box (y in (22, 30]): one run of matter, as a knife lying on a ceramic plate of its density.
Volume blockOnPlate() {
  return makeFieldVolume(48, [](Vec3f p) {
    const bool block = p.x > 18.f && p.x < 30.f && p.z > 18.f && p.z < 30.f && p.y > 30.f && p.y < 34.f;
    return block || (p.y > 22.f && p.y <= 30.f) ? 0.9f : 0.f;
  });
}

// The block on its plate seen from the front, the lens on the block.
struct BlockOnPlateLens {
  Volume volume = blockOnPlate();
  Vec3f target{24.f, 32.f, 24.f};
  RenderView view = standoffView(target);
  std::vector<Vec4f> lut = bakeTransferFunction(view.transferFunction);
  Vec3f axis{0.f, 1.f, 0.f};
  BoxMm block{{17.f, 29.f, 17.f}, {31.f, 35.f, 31.f}};  // the block padded by a voxel
};

TEST(LensAuto, TargetBoundsKeepAnItemOfItsMaterialThatItTouchesOutOfTheTarget) {
  BlockOnPlateLens scene;
  auto& [volume, target, view, lut, axis, block] = scene;

  const TargetRegion unbounded = growTargetRegion(volume, lut, target, axis);
  ASSERT_TRUE(regionContainsVoxel(unbounded, 8, 25, 8)) << "unbounded, the plate is grown into the target";
  const TargetRegion bounded = growTargetRegion(volume, lut, target, axis, block);
  EXPECT_TRUE(regionContainsVoxel(bounded, 24, 32, 24));
  EXPECT_FALSE(regionContainsVoxel(bounded, 8, 25, 8)) << "bounded, the plate is not the target";

  // Unbounded, the target's own matter runs on through the plate to y = 22 and the free space beyond it reaches the
  // box's face; bounded, the plate is matter in front from the box's face at y = 29, 3 mm from the target (within
  // a sample step and the margin).
  EXPECT_GT(freeAxisMm(volume, lut, target, axis, 100.f), 20.f);
  const float free = freeAxisMm(volume, lut, target, axis, 100.f, block);
  EXPECT_GT(free, 1.f);
  EXPECT_LE(free, 3.5f);

  const float standoffUnbounded = *resolveLens(volume, view).settings.standoffMm;
  EXPECT_GT(standoffUnbounded, 8.f) << "unbounded, the stop point may stand in the plate";
  view.lens->targetBoundsMm = block;
  const float standoff = *resolveLens(volume, view).settings.standoffMm;
  EXPECT_LE(standoff, free + 1e-3f) << "bounded, the stop point stays in front of the plate's face";
}

bool sameRegion(const TargetRegion& a, const TargetRegion& b) {
  return a.empty == b.empty && a.truncated == b.truncated && a.inside == b.inside && a.origin.x == b.origin.x &&
         a.origin.y == b.origin.y && a.origin.z == b.origin.z && a.size.x == b.size.x && a.size.y == b.size.y &&
         a.size.z == b.size.z && a.centerMm.x == b.centerMm.x && a.centerMm.y == b.centerMm.y &&
         a.centerMm.z == b.centerMm.z && a.radiusMm == b.radiusMm;
}

// A region kept by the volume's cache is the one that would be grown: for the same seed, transfer function and
// bounds it answers, for any of them changed it grows anew. The cache keeps its bound of entries, and a resolve
// through it gives the lens a resolve without it gives.
TEST(LensAuto, TheVolumesCacheOfRegionsAnswersOnlyForTheSameSeedTransferFunctionAndBounds) {
  const BlockOnPlateLens scene;
  const auto& [volume, target, view, lut, axis, block] = scene;
  TargetRegionCache regions;

  const TargetRegion grown = growTargetRegion(volume, lut, target, axis);
  const TargetRegion first = growTargetRegion(volume, lut, target, axis, std::nullopt, &regions);
  EXPECT_TRUE(sameRegion(first, grown));
  EXPECT_EQ(regions.size(), 1u);
  const TargetRegion again = growTargetRegion(volume, lut, target, axis, std::nullopt, &regions);
  EXPECT_TRUE(sameRegion(again, grown));
  EXPECT_EQ(regions.size(), 1u) << "the second ask is answered from the cache";

  // Bounds change the region (the plate is left out): a kept unbounded one must not answer.
  const TargetRegion bounded = growTargetRegion(volume, lut, target, axis, block, &regions);
  EXPECT_TRUE(sameRegion(bounded, growTargetRegion(volume, lut, target, axis, block)));
  EXPECT_FALSE(sameRegion(bounded, grown));
  EXPECT_EQ(regions.size(), 2u);

  // Another transfer function (here another threshold and colour) is another key, grown anew.
  const std::vector<Vec4f> blockOnly = bakeTransferFunction(test::stepTransferFunction(0.5f, Vec4f{1, 0, 0, 1}));
  const TargetRegion other = growTargetRegion(volume, blockOnly, target, axis, std::nullopt, &regions);
  EXPECT_TRUE(sameRegion(other, growTargetRegion(volume, blockOnly, target, axis)));
  EXPECT_EQ(regions.size(), 3u);

  // A resolve through the cache gives the lens a resolve without it gives.
  const ResolvedLens plain = resolveLens(volume, view);
  const ResolvedLens cached = resolveLens(volume, view, &regions);
  EXPECT_EQ(*cached.settings.standoffMm, *plain.settings.standoffMm);
  EXPECT_EQ(*cached.settings.fovDegrees, *plain.settings.fovDegrees);

  // Bounded: the oldest entries go.
  for (int i = 0; i < static_cast<int>(TargetRegionCache::kEntries) + 2; ++i) {
    const BoxMm box{{17.f - static_cast<float>(i), 29.f, 17.f}, {31.f, 35.f, 31.f}};
    growTargetRegion(volume, lut, target, axis, box, &regions);
  }
  EXPECT_EQ(regions.size(), TargetRegionCache::kEntries);
}

TEST(LensAuto, FieldOfViewFramesThePickedObject) {
  const Volume volume = makeFieldVolume(48, [](Vec3f p) { return length(p - Vec3f{24, 24, 24}) < 5.f ? 0.9f : 0.f; });
  RenderView view = frontView(48.f, 140.f, 128, 128, 30.f);
  view.transferFunction = test::stepTransferFunction(0.3f, Vec4f{1, 1, 1, 1});
  LensSettings lens;
  lens.centerPx = {64, 64};
  lens.radiusPx = 30.f;
  lens.standoffMm = 10.f;
  lens.fovDegrees.reset();
  view.lens = lens;
  const ResolvedLens resolved = resolveLens(volume, view);
  // Object: voxels with centres inside radius 5 around (24, 24, 24); its sphere reaches their far corners.
  const float pStopY = resolved.settings.target->y - 10.f;
  const float dist = 24.f - pStopY;
  const float radius = 5.f + 0.5f * std::sqrt(3.f);
  const float expected = 2.f * degreesFromRadians(std::asin(radius / dist)) * LensAutoLimits::kAutoFovMargin;
  EXPECT_NEAR(*resolved.settings.fovDegrees, std::min(expected, 180.f), 4.f);
  EXPECT_GE(*resolved.settings.fovDegrees, resolved.alpha0Degrees);
}

}  // namespace
}  // namespace unveil
