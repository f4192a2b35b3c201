// Every render ends: frames with coordinates far beyond the volume (up to the protocol's limit of 1e9 mm), paths
// that turn back, NaN in the parameters. Each render runs under a watchdog, so that a loop that no longer advances
// fails the test instead of hanging it; and every pixel keeps within maxSamplesPerRay and the frame within its
// work bound.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "render/backend.h"
#include "render/volume/host_sampler.h"
#include "render/work_estimate.h"
#include "render_test_util.h"
#include "tests/common/bounded_frames.h"
#include "tests/common/watchdog.h"

namespace unveil {
namespace {

using test::BoundedFrame;
using test::finishesInTime;

const LoadedVolume& bag() {
  static const LoadedVolume volume("demo", makeDemoBag(test::kBoundedBagSize));
  return volume;
}

// The samples of every pixel, counted by the per-pixel code itself on the host.
std::uint32_t mostSamplesOfAPixel(const Volume& volume, const PreparedFrame& frame) {
  std::uint32_t most = 0;
  withHostSampler(volume, [&](const auto& sampler) {
    for (int y = 0; y < frame.params.camera.height; ++y)
      for (int x = 0; x < frame.params.camera.width; ++x) {
        std::uint32_t n = 0;
        renderPixel(frame.params, sampler, x, y, &n);
        most = std::max(most, n);
      }
  });
  return most;
}

class BoundedMarch : public ::testing::TestWithParam<BoundedFrame> {};

TEST_P(BoundedMarch, EndsWithinTheBounds) {
  const BoundedFrame& c = GetParam();
  const auto cpu = makeCpuBackend(0);
  for (bool skipping : {true, false}) {
    RenderView view = c.view;
    view.emptySpaceSkipping = skipping;
    const std::string what = c.name + (skipping ? " (skipping)" : " (no skipping)");
    const PreparedFrame frame =
        finishesInTime("preparing " + what, [&] { return prepareFrame(bag().volume, &bag().ranges, view); });
    ImageRgba8 image;
    const RenderStats stats = finishesInTime("rendering " + what, [&] { return cpu->render(bag(), frame, image); });
    EXPECT_EQ(stats.pixels, static_cast<std::uint64_t>(view.width) * view.height) << what;
    const RenderWork work = estimateRenderWork(frame, bag().volume);
    EXPECT_LE(stats.samples, work.samples) << what;
    const std::uint32_t most =
        finishesInTime("counting " + what, [&] { return mostSamplesOfAPixel(bag().volume, frame); });
    EXPECT_LE(static_cast<float>(most), maxSamplesPerRay(frame.params)) << what;
    // Picking walks the same paths.
    const Vec2f centre{0.5f * static_cast<float>(view.width), 0.5f * static_cast<float>(view.height)};
    finishesInTime("picking " + what, [&] { return pickAt(bag().volume, frame, centre); });
  }
}

INSTANTIATE_TEST_SUITE_P(FarAndOdd, BoundedMarch, ::testing::ValuesIn(test::boundedFrames()),
                         [](const auto& param) { return param.param.name; });

// The render from the report: a 64x64 REST render of the demo bag whose lens path runs through waypoints 1e7 mm
// away. Its lens interior still shows the volume, seen along the centre line that comes back to the target.
TEST(BoundedMarchReport, FarWaypointsRenderTheLensInterior) {
  const RenderView view = test::boundedFrames().front().view;
  ASSERT_EQ(view.lens->path.size(), 2u);
  const auto cpu = makeCpuBackend(0);
  const PreparedFrame frame =
      finishesInTime("preparing", [&] { return prepareFrame(bag().volume, &bag().ranges, view); });
  EXPECT_EQ(frame.params.lens.localSegments, 1);
  ImageRgba8 image;
  finishesInTime("rendering", [&] { return cpu->render(bag(), frame, image); });
  // The lens centre looks along the centre line, which ends at the picked target in front of the stop point: it
  // is not the background.
  const std::uint8_t* centre = image.at(32, 32);
  EXPECT_GT(centre[0] + centre[1] + centre[2], 0) << "the lens centre shows nothing of the volume";
}

// Non-finite values are refused when the frame is prepared, with a message naming the field.
TEST(BoundedMarchInputs, NonFiniteValuesAreRefused) {
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  const RenderView base = test::boundedFrames().front().view;
  auto refused = [&](RenderView view, const std::string& field) {
    try {
      prepareFrame(bag().volume, &bag().ranges, view);
      ADD_FAILURE() << field << ": accepted";
    } catch (const FrameError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  RenderView v = base;
  v.lens->target = Vec3f{nan, 0, 0};
  refused(v, "lens.target");
  v = base;
  v.lens->path[1].y = inf;
  refused(v, "lens.path");
  v = base;
  v.lens->standoffMm = nan;
  refused(v, "lens.standoffMm");
  v = base;
  v.lens->centerPx.x = nan;
  refused(v, "lens.centerPx");
  v = base;
  v.camera.eye.z = nan;
  refused(v, "camera.eye");
  v = base;
  v.camera.up = Vec3f{inf, 0, 1};
  refused(v, "camera.up");
  v = base;
  v.stepVoxels = nan;
  refused(v, "stepVoxels");
  v = base;
  v.stepVoxels = 1e-30f;
  refused(v, "stepVoxels");
}

// NaN that reaches the per-pixel code anyway (parameters built by hand) ends the segments it touches.
TEST(BoundedMarchInputs, NanInThePreparedParametersEndsTheRender) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  RenderView view = test::boundedFrames().front().view;
  view.lens->path.clear();
  view.lens->target = demoBagLayout().visibleTip;
  view.lens->standoffMm = 30.f;
  const auto cpu = makeCpuBackend(0);
  struct Poison {
    const char* name;
    void (*apply)(RenderParams&, float);
  };
  const Poison poisons[] = {
      {"pStop", [](RenderParams& p, float v) { p.lens.pStop.x = v; }},
      {"fishAxis", [](RenderParams& p, float v) { p.lens.fishAxis.y = v; }},
      {"legPoint", [](RenderParams& p, float v) { p.lens.legPoint[1].z = v; }},
      {"legStartS", [](RenderParams& p, float v) { p.lens.legStartS[1] = v; }},
      {"eye", [](RenderParams& p, float v) { p.camera.eye.x = v; }},
      {"forward", [](RenderParams& p, float v) { p.camera.forward.z = v; }},
      {"stepMm", [](RenderParams& p, float v) { p.stepMm = v; }},
      {"boxMax", [](RenderParams& p, float v) { p.boxMax.y = v; }},
  };
  for (const Poison& poison : poisons) {
    for (float value : {nan, std::numeric_limits<float>::infinity(), 1e30f, 0.f}) {
      PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
      poison.apply(frame.params, value);
      ImageRgba8 image;
      finishesInTime(std::string("rendering with ") + poison.name + " = " + std::to_string(value),
                     [&] { return cpu->render(bag(), frame, image); });
      finishesInTime(std::string("picking with ") + poison.name,
                     [&] { return pickAt(bag().volume, frame, Vec2f{32.f, 32.f}); });
    }
  }
}

// A lens whose path turns back towards the eye: in the blend around w = 1/2 the ray barely moves. Its samples stay
// at least kMinSegmentSpeed steps apart in the world, so a pixel takes at most a few times a straight ray's.
TEST(BoundedMarchInputs, APathThatTurnsBackTakesBoundedSamples) {
  RenderView view = test::boundedFrames().front().view;
  const CameraSettings& cam = view.camera;
  const Vec3f back = cam.eye + normalize(cam.eye - cam.center) * 200.f;  // behind the eye
  view.lens->path = {back};
  view.lens->target = demoBagLayout().visibleTip;
  view.lens->standoffMm = 10.f;
  view.lens->falloff = kFalloffQuadratic;  // every weight in (0, 1) occurs
  view.lens->radiusPx = 30.f;
  view.emptySpaceSkipping = false;
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
  const std::uint32_t most = finishesInTime("counting", [&] { return mostSamplesOfAPixel(bag().volume, frame); });
  // Each of the path's segments (two legs and the fan) crosses the box once.
  const float straight = length(frame.params.boxMax) / frame.params.stepMm + 2.f;
  const float segments = static_cast<float>(frame.params.lens.legCount + 1);
  EXPECT_GT(most, 0u);
  EXPECT_LE(static_cast<float>(most), segments * straight / kMinSegmentSpeed);
  ImageRgba8 image;
  const RenderStats stats = finishesInTime("rendering", [&] { return makeCpuBackend(0)->render(bag(), frame, image); });
  EXPECT_LE(stats.samples, estimateRenderWork(frame, bag().volume).samples);
}

}  // namespace
}  // namespace unveil
