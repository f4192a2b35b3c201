// The six invariants of docs/lens.md that every backend must pass, here on the CPU backend.
#include <gtest/gtest.h>

#include <cmath>

#include "render/demo/demo_bag.h"
#include "render_test_util.h"

namespace unveil {
namespace {

using test::constantTransferFunction;
using test::frontView;
using test::makeFieldVolume;
using test::renderCpu;

float lensRadiusOf(const LensSettings& lens, int x, int y) {
  const float dx = static_cast<float>(x) + 0.5f - lens.centerPx.x;
  const float dy = static_cast<float>(y) + 0.5f - lens.centerPx.y;
  return std::sqrt(dx * dx + dy * dy) / lens.radiusPx;
}

RenderView demoView(int w, int h) {
  RenderView view;
  view.width = w;
  view.height = h;
  view.camera = demoBagDefaultCamera();
  return view;
}

LensSettings demoLens(const RenderView& view) {
  const CameraFrame cam = makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up,
                                          view.camera.fovYDegrees, view.width, view.height);
  LensSettings lens;
  Vec2f tip;
  EXPECT_TRUE(projectToScreen(cam, demoBagLayout().visibleTip, tip));
  lens.centerPx = tip;
  lens.radiusPx = 45.f;
  lens.target = demoBagLayout().visibleTip;
  lens.standoffMm = 30.f;
  lens.fovDegrees = 120.f;
  return lens;
}

// Invariant 1: pixels outside the lens are identical to the render without a lens.
TEST(LensInvariants, PixelsOutsideTheLensAreUnchanged) {
  const Volume bag = makeDemoBag(64);
  RenderView view = demoView(200, 150);
  const ImageRgba8 plain = renderCpu(bag, view);
  for (LensFalloff falloff : {kFalloffSmooth, kFalloffQuadratic}) {
    LensSettings lens = demoLens(view);
    lens.falloff = falloff;
    view.lens = lens;
    const ImageRgba8 lensed = renderCpu(bag, view);
    int outside = 0, changedInside = 0;
    for (int y = 0; y < view.height; ++y)
      for (int x = 0; x < view.width; ++x) {
        if (lensRadiusOf(lens, x, y) >= 1.f) {
          ++outside;
          ASSERT_EQ(test::maxChannelDiff(plain, lensed, x, y), 0) << "pixel " << x << "," << y;
        } else if (test::maxChannelDiff(plain, lensed, x, y) > 8) {
          ++changedInside;
        }
      }
    EXPECT_GT(outside, 20000);
    EXPECT_GT(changedInside, 500) << "the lens must change the image inside it";
  }
}

// Invariant 2: progress 0 gives exactly the render without a lens.
TEST(LensInvariants, ZeroProgressIsTheRenderWithoutALens) {
  const Volume bag = makeDemoBag(64);
  RenderView view = demoView(160, 120);
  const ImageRgba8 plain = renderCpu(bag, view);
  LensSettings lens = demoLens(view);
  lens.progress = 0.f;
  lens.focusTransferFunction = transferFunctionPreset("grayscale");
  view.lens = lens;
  EXPECT_EQ(renderCpu(bag, view).pixels, plain.pixels);
  // And a little progress already changes it.
  lens.progress = 0.3f;
  view.lens = lens;
  EXPECT_NE(renderCpu(bag, view).pixels, plain.pixels);
}

// Invariant 3: with a = 1 an opaque occluder placed off the axis, in front of the target, does not appear in the
// central part of the lens; the target does. Checked by comparing with the same scene without the occluder.
TEST(LensInvariants, FullAttractionRemovesOffAxisOccluders) {
  // Target: a sphere at the centre. Occluder: a plate between it and the eye, with a small hole on the axis.
  auto scene = [](bool withOccluder) {
    return makeFieldVolume(48, [withOccluder](Vec3f p) {
      if (length(p - Vec3f{24, 24, 24}) < 6.f) return 0.9f;
      const float rHole = std::sqrt((p.x - 24) * (p.x - 24) + (p.z - 24) * (p.z - 24));
      if (withOccluder && p.y > 10.f && p.y < 13.f && rHole > 3.f) return 0.9f;
      return 0.f;
    });
  };
  const Volume full = scene(true), targetOnly = scene(false);
  RenderView view = frontView(48.f, 140.f, 128, 128, 30.f);
  view.transferFunction = test::stepTransferFunction(0.4f, Vec4f{1, 0.8f, 0.5f, 1});
  view.shading.enabled = 1;
  view.stepVoxels = 0.25f;
  const ImageRgba8 plainFull = renderCpu(full, view), plainTarget = renderCpu(targetOnly, view);
  LensSettings lens;
  lens.centerPx = {64, 64};
  lens.radiusPx = 40.f;
  lens.target = Vec3f{24, 18, 24};
  lens.standoffMm = 3.f;
  lens.fovDegrees = 60.f;
  lens.attraction = 1.f;
  view.lens = lens;
  const ImageRgba8 lensedFull = renderCpu(full, view), lensedTarget = renderCpu(targetOnly, view);
  int differedBefore = 0, checked = 0;
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 128; ++x) {
      if (lensRadiusOf(lens, x, y) >= 0.7f) continue;
      ++checked;
      if (test::maxChannelDiff(plainFull, plainTarget, x, y) > 16) ++differedBefore;
      ASSERT_LE(test::maxChannelDiff(lensedFull, lensedTarget, x, y), 1) << "occluder visible at " << x << "," << y;
      ASSERT_GT(lensedFull.at(x, y)[0], 20) << "target missing at " << x << "," << y;
    }
  EXPECT_GT(differedBefore, checked * 3 / 4) << "without the lens the occluder must hide most of the target";
}

// Invariant 4: with a = 1 a small bright voxel at angle phi from the axis, seen from pStop, appears at lens
// radius r = 2 phi / alpha in the direction of its offset.
TEST(LensInvariants, FishEyeIsEquidistant) {
  const Vec3f target{32, 32, 32};
  const float standoff = 10.f, alphaDegrees = 90.f;
  const Vec3f pStop = target - Vec3f{0, standoff, 0};  // the axis is +y for the front view
  const float phiRight = radiansFromDegrees(20.f), phiUp = radiansFromDegrees(30.f), dist = 16.f;
  const Vec3f blobRight = pStop + Vec3f{std::sin(phiRight), std::cos(phiRight), 0} * dist;
  const Vec3f blobUp = pStop + Vec3f{0, std::cos(phiUp), std::sin(phiUp)} * dist;
  const Volume volume = makeFieldVolume(64, [&](Vec3f p) {
    const float a = length(p - blobRight), b = length(p - blobUp);
    return std::exp(-a * a / 2.f) + std::exp(-b * b / 2.f);
  });
  RenderView view = frontView(64.f, 200.f, 128, 128, 30.f);
  view.transferFunction = test::stepTransferFunction(0.3f, Vec4f{1, 1, 1, 1});
  view.stepVoxels = 0.25f;
  LensSettings lens;
  lens.centerPx = {64, 64};
  lens.radiusPx = 50.f;
  lens.target = target;
  lens.standoffMm = standoff;
  lens.fovDegrees = alphaDegrees;
  view.lens = lens;
  const ImageRgba8 img = renderCpu(volume, view);
  // Intensity-weighted centroids of the bright pixels right and above the lens centre.
  auto centroid = [&](bool right) {
    double sx = 0, sy = 0, sw = 0;
    for (int y = 0; y < 128; ++y)
      for (int x = 0; x < 128; ++x) {
        const float r = lensRadiusOf(lens, x, y);
        if (r >= 0.8f) continue;
        const float fx = static_cast<float>(x) + 0.5f - 64.f, fy = static_cast<float>(y) + 0.5f - 64.f;
        const bool isRight = fx > std::fabs(fy);
        const bool isUp = -fy > std::fabs(fx);
        if ((right && !isRight) || (!right && !isUp)) continue;
        const double w = img.at(x, y)[0];
        sx += w * (x + 0.5);
        sy += w * (y + 0.5);
        sw += w;
      }
    EXPECT_GT(sw, 0.0);
    return Vec2f{static_cast<float>(sx / sw), static_cast<float>(sy / sw)};
  };
  const float alpha = radiansFromDegrees(alphaDegrees);
  const Vec2f right = centroid(true), up = centroid(false);
  EXPECT_NEAR(right.x, 64.f + 50.f * 2.f * phiRight / alpha, 1.5f);
  EXPECT_NEAR(right.y, 64.f, 1.5f);
  EXPECT_NEAR(up.x, 64.f, 1.5f);
  EXPECT_NEAR(up.y, 64.f - 50.f * 2.f * phiUp / alpha, 1.5f);
}

// Invariant 5: a homogeneous slab seen through the lens has the transmittance of its covered path length.
TEST(LensInvariants, OpacityCorrectionOnBentPaths) {
  const float alpha = 0.03f;
  const Volume volume = makeFieldVolume(40, [](Vec3f) { return 0.5f; });
  RenderView view = frontView(40.f, 120.f, 128, 128, 30.f);
  view.transferFunction = constantTransferFunction(Vec4f{1, 1, 1, alpha});
  view.stepVoxels = 0.1f;
  LensSettings lens;
  lens.centerPx = {64, 64};
  lens.radiusPx = 50.f;
  lens.target = Vec3f{20, 20, 20};
  lens.standoffMm = 16.f;
  lens.fovDegrees = 180.f;
  lens.attraction = 0.6f;
  lens.falloff = kFalloffQuadratic;
  view.lens = lens;
  const ImageRgba8 img = renderCpu(volume, view);
  const PreparedFrame frame = prepareFrame(volume, nullptr, view);
  int detectable = 0;
  for (float r : {0.f, 0.3f, 0.5f, 0.7f, 0.85f, 0.95f}) {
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
  // The bent paths really do cover other lengths than the distance travelled in s, so the check above would
  // fail without the correction.
  EXPECT_GE(detectable, 2);
}

// Invariant 6: colour differences across the lens border are no larger than between neighbouring pixels of
// the render without a lens, for a smooth volume.
TEST(LensInvariants, NoSeamAtTheLensBorder) {
  const Volume volume = makeFieldVolume(48, [](Vec3f p) {
    return 0.5f + 0.35f * std::sin(p.x / 6.f) * std::cos(p.z / 8.f) * std::cos(p.y / 11.f);
  });
  RenderView view = frontView(48.f, 130.f, 160, 160, 30.f);
  view.transferFunction = {{{0.f, Vec4f{0, 0, 0, 0}}, {1.f, Vec4f{1, 0.8f, 0.6f, 0.15f}}}};
  const ImageRgba8 plain = renderCpu(volume, view);
  int plainMax = 0;
  for (int y = 0; y + 1 < 160; ++y)
    for (int x = 0; x + 1 < 160; ++x) {
      for (int c = 0; c < 3; ++c) {
        plainMax = std::max({plainMax, std::abs(plain.at(x, y)[c] - plain.at(x + 1, y)[c]),
                             std::abs(plain.at(x, y)[c] - plain.at(x, y + 1)[c])});
      }
    }
  LensSettings lens;
  lens.centerPx = {80, 80};
  lens.radiusPx = 50.f;
  lens.target = Vec3f{24, 24, 24};
  lens.standoffMm = 10.f;
  lens.fovDegrees = 120.f;
  view.lens = lens;
  const ImageRgba8 lensed = renderCpu(volume, view);
  int borderMax = 0, pairs = 0;
  auto consider = [&](int x0, int y0, int x1, int y1) {
    const bool in0 = lensRadiusOf(lens, x0, y0) < 1.f, in1 = lensRadiusOf(lens, x1, y1) < 1.f;
    if (in0 == in1) return;
    ++pairs;
    for (int c = 0; c < 3; ++c) {
      borderMax = std::max(borderMax, std::abs(lensed.at(x0, y0)[c] - lensed.at(x1, y1)[c]));
    }
  };
  for (int y = 0; y + 1 < 160; ++y)
    for (int x = 0; x + 1 < 160; ++x) {
      consider(x, y, x + 1, y);
      consider(x, y, x, y + 1);
    }
  EXPECT_GT(pairs, 200);
  EXPECT_GT(plainMax, 0);
  EXPECT_LE(borderMax, plainMax + 1) << "a seam at the border (plain neighbours differ by at most " << plainMax << ")";
}

}  // namespace
}  // namespace unveil

namespace unveil {
namespace {

// The lens may carry its own transfer function: it applies inside the lens disk only.
TEST(LensFocus, FocusTransferFunctionAppliesInsideTheLensOnly) {
  const Volume volume = makeFieldVolume(32, [](Vec3f) { return 0.5f; });
  RenderView view = frontView(32.f, 80.f, 96, 96, 30.f);
  view.transferFunction = constantTransferFunction(Vec4f{1, 1, 1, 0.05f});
  LensSettings lens;
  lens.centerPx = {48, 48};
  lens.radiusPx = 20.f;
  lens.target = Vec3f{16, 16, 16};
  lens.standoffMm = 5.f;
  lens.focusTransferFunction = constantTransferFunction(Vec4f{1, 0, 0, 0.05f});
  view.lens = lens;
  const ImageRgba8 img = renderCpu(volume, view);
  int inside = 0, outside = 0;
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 96; ++x) {
      const float r = lensRadiusOf(lens, x, y);
      const std::uint8_t* p = img.at(x, y);
      if (r < 1.f) {
        ++inside;
        ASSERT_GT(p[0], 20) << x << "," << y;
        ASSERT_EQ(p[1], 0) << x << "," << y;
      } else if (p[0] > 20) {
        ++outside;
        ASSERT_EQ(p[0], p[1]) << "outside the lens the global grey applies, at " << x << "," << y;
      }
    }
  EXPECT_GT(inside, 1000);
  EXPECT_GT(outside, 1000);
}

// A polyline path replaces the straight axis: the centre ray runs through the waypoints to the stop point.
TEST(LensPath, CentreRayFollowsTheWaypoints) {
  const Volume volume = makeFieldVolume(32, [](Vec3f) { return 0.f; });
  RenderView view = frontView(32.f, 80.f, 96, 96, 30.f);
  LensSettings lens;
  lens.centerPx = {48, 48};
  lens.radiusPx = 30.f;
  lens.target = Vec3f{16, 20, 16};
  lens.standoffMm = 4.f;
  const Vec3f w1{10, 6, 18}, w2{14, 12, 12};
  lens.path = {w1, w2};
  view.lens = lens;
  const PreparedFrame frame = prepareFrame(volume, nullptr, view);
  RayPath path;
  ASSERT_TRUE(computeRayPath(frame.params, 48.f, 48.f, path));  // u = 0: the lens centre, w = 1
  ASSERT_EQ(path.count, 4);  // three legs (eye side -> w1 -> w2 -> pStop) and the fan
  auto endOf = [&](int i) {
    const RaySegment s = pathSegment(frame.params.lens, path, i);
    return s.origin + s.velocity * s.sEnd;
  };
  EXPECT_NEAR(length(endOf(0) - w1), 0.f, 1e-3f);
  EXPECT_NEAR(length(endOf(1) - w2), 0.f, 1e-3f);
  const Vec3f pStop = *lens.target - normalize(*lens.target - w2) * 4.f;
  EXPECT_NEAR(length(endOf(2) - pStop), 0.f, 1e-3f);
  // The fan starts where the last leg ends and looks along the last leg.
  const RaySegment fan = pathSegment(frame.params.lens, path, 3);
  EXPECT_NEAR(length(fan.origin + fan.velocity * fan.sBegin - pStop), 0.f, 1e-3f);
  EXPECT_NEAR(dot(normalize(fan.velocity), normalize(*lens.target - w2)), 1.f, 1e-4f);
  // Consecutive segments meet: the path is continuous.
  for (int i = 0; i + 1 < path.count; ++i) {
    const RaySegment a = pathSegment(frame.params.lens, path, i), b = pathSegment(frame.params.lens, path, i + 1);
    EXPECT_NEAR(length((a.origin + a.velocity * a.sEnd) - (b.origin + b.velocity * b.sBegin)), 0.f, 1e-3f) << i;
  }
}

}  // namespace
}  // namespace unveil
