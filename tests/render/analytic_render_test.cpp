// Renders with known answers: empty space gives the background, a homogeneous slab gives Beer-Lambert
// transmittance at any step size, an opaque transfer function stops at the first sample.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "render/demo/demo_bag.h"
#include "render/volume/host_sampler.h"
#include "render_test_util.h"

namespace unveil {
namespace {

using test::constantTransferFunction;
using test::frontView;
using test::makeFieldVolume;
using test::renderCpu;

float channel(const ImageRgba8& img, int x, int y, int c = 0) { return static_cast<float>(img.at(x, y)[c]) / 255.f; }

// Length of the primary ray of pixel (x, y) inside the box.
float pathLengthInBox(const Volume& volume, const RenderView& view, int x, int y) {
  const PreparedFrame f = prepareFrame(volume, nullptr, view);
  const Vec3f d = rayDirection(f.params.camera, static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f);
  const SlabHit h = intersectBox(f.params.camera.eye, d, Vec3f{0, 0, 0}, f.params.boxMax);
  return h.tFar > h.tNear ? h.tFar - std::max(h.tNear, 0.f) : 0.f;
}

TEST(AnalyticRender, ValuesBelowTheClearBoundHaveNoOpacity) {
  // The marcher skips the table lookup below visibleFrom: that must never hide a visible value, and the bound
  // must lie within one table entry of the first visible one.
  const Volume volume = makeFieldVolume(8, [](Vec3f) { return 0.f; });
  for (const float firstVisible : {0.f, 0.08f, 0.3001f, 0.999f}) {
    RenderView view = frontView(8.f, 30.f);
    view.transferFunction = {{{0.f, Vec4f{1, 1, 1, 0}}, {firstVisible, Vec4f{1, 1, 1, 0}},
                              {std::min(firstVisible + 0.01f, 1.f), Vec4f{1, 1, 1, 0.5f}}, {1.f, Vec4f{1, 1, 1, 0.5f}}}};
    const PreparedFrame f = prepareFrame(volume, nullptr, view);
    const TransferFunctionView& tf = f.params.transferFunction;
    const float step = 1.f / static_cast<float>(tf.size - 1);
    EXPECT_GT(tf.visibleFrom, firstVisible - 2.f * step) << firstVisible;
    float v = tf.visibleFrom;
    for (int i = 0; i < 1000; ++i) {  // the floats right below the bound
      v = std::nextafter(v, -1.f);
      ASSERT_EQ(lookupTransferFunction(tf, v).w, 0.f) << firstVisible << " at " << v;
    }
    for (int i = 1; i <= 1000; ++i) {  // and further down, over three table entries
      const float below = tf.visibleFrom - 3.f * step * static_cast<float>(i) / 1000.f;
      ASSERT_EQ(lookupTransferFunction(tf, below).w, 0.f) << firstVisible << " at " << below;
    }
    EXPECT_EQ(lookupTransferFunction(tf, -1.f).w, 0.f);
  }
  RenderView clear = frontView(8.f, 30.f);
  clear.transferFunction = {{{0.f, Vec4f{1, 1, 1, 0}}, {1.f, Vec4f{1, 1, 1, 0}}}};
  EXPECT_EQ(prepareFrame(volume, nullptr, clear).params.transferFunction.visibleFrom, INFINITY);
  RenderView fromZero = frontView(8.f, 30.f);
  fromZero.transferFunction = {{{0.f, Vec4f{1, 1, 1, 0.2f}}, {1.f, Vec4f{1, 1, 1, 0.2f}}}};
  EXPECT_EQ(prepareFrame(volume, nullptr, fromZero).params.transferFunction.visibleFrom, -INFINITY);
}

TEST(AnalyticRender, EmptyVolumeGivesTheBackgroundExactly) {
  const Volume volume = makeFieldVolume(24, [](Vec3f) { return 0.f; });
  RenderView view = frontView(24.f, 60.f);
  view.transferFunction = test::stepTransferFunction(0.5f, Vec4f{1, 1, 1, 1});
  view.background = {0.2f, 0.4f, 0.6f};
  view.shading.enabled = 1;
  for (bool withLens : {false, true}) {
    if (withLens) {
      LensSettings lens;
      lens.centerPx = {48, 48};
      lens.radiusPx = 30;
      lens.target = Vec3f{12, 12, 12};
      lens.standoffMm = 4.f;
      view.lens = lens;
    }
    const ImageRgba8 img = renderCpu(volume, view);
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x) {
        ASSERT_EQ(img.at(x, y)[0], 51);
        ASSERT_EQ(img.at(x, y)[1], 102);
        ASSERT_EQ(img.at(x, y)[2], 153);
      }
  }
}

TEST(AnalyticRender, PixelsAroundTheBoxOnScreenAreThoseOfTheirRays) {
  // The CPU renderer gives the pixels outside the box's projected corners the background without casting their
  // rays: every pixel must still be what its own ray gives, up to the last pixel at the box's silhouette, with the
  // box in the middle, cut by the image's edges, seen along a diagonal, and with the eye inside it.
  const Volume volume = makeFieldVolume(16, [](Vec3f) { return 1.f; });
  struct Case {
    const char* name;
    Vec3f eye, center;
  };
  const Case cases[] = {{"middle", {8, -40, 8}, {8, 8, 8}},
                        {"cut by the edges", {30, -30, 20}, {-2, 10, 0}},
                        {"diagonal", {-25, -30, 40}, {8, 8, 8}},
                        {"eye inside", {8, 8, 8}, {20, 30, 10}}};
  for (const Case& c : cases) {
    RenderView view = frontView(16.f, 40.f, 97, 61);
    view.camera = CameraSettings{c.eye, c.center, Vec3f{0, 0, 1}, 35.f};
    view.transferFunction = constantTransferFunction(Vec4f{1, 0.5f, 0.25f, 0.7f});
    view.background = {0.2f, 0.4f, 0.6f};
    view.emptySpaceSkipping = false;
    const PreparedFrame frame = prepareFrame(volume, nullptr, view);
    ImageRgba8 image;
    CpuRenderer(2, CpuCodePath::kPortable).render(volume, frame, image);
    int background = 0;
    withHostSampler(volume, [&](const auto& sampler) {
      for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
          const Vec4f expected = renderPixel(frame.params, sampler, x, y, nullptr);
          const float rgba[4] = {expected.x, expected.y, expected.z, expected.w};
          for (int k = 0; k < 4; ++k) {
            ASSERT_EQ(image.at(x, y)[k], static_cast<std::uint8_t>(std::clamp(rgba[k], 0.f, 1.f) * 255.f + 0.5f))
                << c.name << " at " << x << ", " << y << " channel " << k;
          }
          background += image.at(x, y)[2] == 153 ? 1 : 0;
        }
    });
    // Both the box and the background are on screen, but for the eye inside the box.
    if (std::string(c.name) != "eye inside") {
      EXPECT_GT(background, 0) << c.name;
      EXPECT_LT(background, image.width * image.height) << c.name;
    }
  }
}

TEST(AnalyticRender, HomogeneousSlabFollowsBeerLambertAtEveryStepSize) {
  const Volume volume = makeFieldVolume(32, [](Vec3f) { return 0.5f; });
  const float alpha = 0.05f;
  RenderView view = frontView(32.f, 80.f);
  view.transferFunction = constantTransferFunction(Vec4f{1, 1, 1, alpha});
  for (float stepVoxels : {0.25f, 0.5f, 1.0f}) {
    view.stepVoxels = stepVoxels;
    const ImageRgba8 img = renderCpu(volume, view);
    for (auto [x, y] : {std::pair{48, 48}, std::pair{40, 55}, std::pair{60, 36}}) {
      const float length = pathLengthInBox(volume, view, x, y);
      ASSERT_GT(length, 30.f);
      const float expected = 1.f - std::pow(1.f - alpha, length / 1.f);
      // Sampling puts the covered length within one step of the exact one; the image is 8-bit.
      const float tolerance = std::log(1.f / (1.f - alpha)) * stepVoxels * (1.f - expected) + 1.5f / 255.f;
      EXPECT_NEAR(channel(img, x, y), expected, tolerance) << "step " << stepVoxels << " pixel " << x << "," << y;
    }
  }
}

TEST(AnalyticRender, SlabOpacityScalesWithSpacing) {
  // Opacity is per voxel of the smallest spacing: the same voxels at 2 mm give the same image.
  const float alpha = 0.05f;
  const Volume fine = makeFieldVolume(32, [](Vec3f) { return 0.5f; }, 1.f);
  const Volume coarse = makeFieldVolume(32, [](Vec3f) { return 0.5f; }, 2.f);
  RenderView view = frontView(32.f, 80.f);
  view.transferFunction = constantTransferFunction(Vec4f{1, 1, 1, alpha});
  RenderView coarseView = frontView(64.f, 160.f);
  coarseView.transferFunction = view.transferFunction;
  const ImageRgba8 a = renderCpu(fine, view), b = renderCpu(coarse, coarseView);
  EXPECT_NEAR(channel(a, 48, 48), channel(b, 48, 48), 2.f / 255.f);
}

TEST(AnalyticRender, OpaqueTransferFunctionStopsAtTheFirstSample) {
  const Volume volume = makeFieldVolume(32, [](Vec3f) { return 0.7f; });
  RenderView view = frontView(32.f, 80.f);
  view.transferFunction = constantTransferFunction(Vec4f{0.2f, 0.6f, 0.9f, 1.f});
  CpuRenderer renderer;
  const PreparedFrame frame = prepareFrame(volume, nullptr, view);
  ImageRgba8 img;
  const RenderStats stats = renderer.render(volume, frame, img);
  std::uint64_t hitPixels = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      if (pathLengthInBox(volume, view, x, y) <= 1.f) continue;  // grazing rays may hold no sample
      ++hitPixels;
      ASSERT_NEAR(img.at(x, y)[0], 51, 1);
      ASSERT_NEAR(img.at(x, y)[1], 153, 1);
      ASSERT_NEAR(img.at(x, y)[2], 230, 1);
    }
  ASSERT_GT(hitPixels, 1000u);
  // One sample per ray that hits (grazing rays may add a few).
  EXPECT_LE(stats.samples, hitPixels + static_cast<std::uint64_t>(img.width * 4));
}

TEST(AnalyticRender, EmptySpaceSkippingDoesNotChangeTheImage) {
  const Volume bag = makeDemoBag(64);
  RenderView view;
  view.width = 160;
  view.height = 120;
  view.camera = demoBagDefaultCamera();
  LensSettings lens;
  lens.centerPx = {96, 64};
  lens.radiusPx = 40;
  lens.target = demoBagLayout().shurikenCenter;
  lens.standoffMm = 30.f;
  for (bool withLens : {false, true}) {
    if (withLens) view.lens = lens;
    const BrickRanges ranges = computeBrickRanges(bag);
    CpuRenderer renderer;
    ImageRgba8 skipped, full;
    view.emptySpaceSkipping = true;
    const RenderStats s1 = renderer.render(bag, prepareFrame(bag, &ranges, view), skipped);
    view.emptySpaceSkipping = false;
    const RenderStats s2 = renderer.render(bag, prepareFrame(bag, &ranges, view), full);
    EXPECT_EQ(skipped.pixels, full.pixels) << "lens " << withLens;
    EXPECT_LT(s1.samples, s2.samples * 3 / 4) << "skipping should avoid most empty samples";
  }
}

TEST(AnalyticRender, CpuBackendIsDeterministicAcrossThreadCounts) {
  const Volume bag = makeDemoBag(48);
  RenderView view;
  view.width = 120;
  view.height = 90;
  view.camera = demoBagDefaultCamera();
  const ImageRgba8 one = renderCpu(bag, view, true, 1), three = renderCpu(bag, view, true, 3);
  EXPECT_EQ(one.pixels, three.pixels);
}

TEST(AnalyticRender, ShadingDarkensSurfacesSeenAtGrazingAngles) {
  // A sphere under the head light: its rim faces away from the eye, its centre faces it.
  const Volume volume = makeFieldVolume(48, [](Vec3f p) {
    return length(p - Vec3f{24, 24, 24}) < 16.f ? 1.f : 0.f;
  });
  RenderView view = frontView(48.f, 140.f, 128, 128, 30.f);
  view.transferFunction = test::stepTransferFunction(0.5f, Vec4f{1, 1, 1, 1});
  view.shading = ShadingParams{1, 0.1f, 0.9f, 0.f, 1.f};
  const ImageRgba8 img = renderCpu(volume, view);
  const float centre = channel(img, 64, 64);
  float rim = 1.f;
  for (int x = 0; x < 64; ++x) {
    if (img.at(x, 64)[0] > 0) {
      rim = channel(img, x, 64);
      break;
    }
  }
  EXPECT_GT(centre, 0.9f);
  EXPECT_LT(rim, 0.75f * centre);
}

}  // namespace
}  // namespace unveil
