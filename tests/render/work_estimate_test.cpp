// estimateRenderWork: an upper bound of the samples a render takes, on varied views of the demo bag (cameras around,
// near, inside and far from it, lenses of every kind, steps and sizes), and not a loose one on typical frames.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/work_estimate.h"
#include "render_test_util.h"
#include "tests/common/bounded_frames.h"

namespace unveil {
namespace {

// On typical frames without empty-space skipping, the bound is within this factor of the samples taken (skipping
// and early termination lower the real count by what the data allows, which a bound from geometry cannot know).
constexpr double kMaxLooseness = 10.0;

const LoadedVolume& bag() {
  static const LoadedVolume volume("demo", makeDemoBag(96));
  return volume;
}

struct View {
  std::string name;
  RenderView view;
  bool typical = true;  // a frame a screener would look at: the bag in view, a step near the default
};

RenderView around(Vec3f direction, float distanceMm, float fovDegrees, int w = 96, int h = 72) {
  RenderView v;
  v.width = w;
  v.height = h;
  const Vec3f c{300, 300, 300};
  const Vec3f d = normalize(direction);
  const Vec3f up = std::fabs(d.z) > 0.9f ? Vec3f{0, 1, 0} : Vec3f{0, 0, 1};
  v.camera = CameraSettings{c + d * distanceMm, c, up, fovDegrees};
  return v;
}

LensSettings lensAt(Vec2f centerPx, float radiusPx) {
  LensSettings l;
  l.centerPx = centerPx;
  l.radiusPx = radiusPx;
  l.target = demoBagLayout().visibleTip;
  l.standoffMm = 30.f;
  return l;
}

std::vector<View> variedViews() {
  std::vector<View> views;
  RenderView base;
  base.width = 120;
  base.height = 90;
  base.camera = demoBagDefaultCamera();
  views.push_back({"default", base});
  const CameraFrame cam = makeCameraFrame(base.camera.eye, base.camera.center, base.camera.up,
                                          base.camera.fovYDegrees, base.width, base.height);
  Vec2f tip;
  projectToScreen(cam, demoBagLayout().visibleTip, tip);
  RenderView v = base;
  v.lens = lensAt(tip, 30.f);
  views.push_back({"lens", v});
  v.lens->yawDegrees = 35.f;
  v.lens->pitchDegrees = -20.f;
  v.lens->fovDegrees = 180.f;
  v.lens->attraction = 0.5f;
  v.lens->falloff = kFalloffQuadratic;
  views.push_back({"lens-turned-wide", v});
  v = base;
  v.lens = lensAt(tip, 40.f);
  v.lens->path = {demoBagLayout().visibleTip + Vec3f{0, -150, 60},
                  demoBagLayout().occludingMugCenter + Vec3f{60, -60, 0}};
  views.push_back({"lens-path", v});
  v.lens->progress = 0.3f;
  views.push_back({"lens-opening", v});
  v = base;
  v.lens = lensAt(Vec2f{-10.f, 45.f}, 45.f);  // centre off the left edge
  views.push_back({"lens-at-the-edge", v});
  v = base;
  v.lens = lensAt(tip, 30.f);
  v.lens->standoffMm.reset();
  v.lens->fovDegrees.reset();
  views.push_back({"lens-automatic", v});
  const Vec3f directions[] = {{1, 0, 0}, {-1, 0.1f, 0}, {0, 1, 0.2f}, {0, -1, 0}, {0.1f, 0, 1},
                              {0, 0.2f, -1}, {1, 1, 1}, {-1, 0.5f, -0.7f}};
  int i = 0;
  for (const Vec3f& d : directions) views.push_back({"around-" + std::to_string(i++), around(d, 1400.f, 40.f)});
  views.push_back({"close-wide", around({0.3f, -1, 0.2f}, 560.f, 90.f)});
  views.push_back({"zoomed-in", around({0.3f, -1, 0.2f}, 1400.f, 8.f)});
  views.push_back({"tall-image", around({0.6f, -1, 0.3f}, 1500.f, 35.f, 40, 130)});
  v = around({0.6f, -1, 0.3f}, 1500.f, 35.f, 150, 40);
  v.stepVoxels = 0.25f;
  views.push_back({"wide-image-fine-step", v});
  v = around({0.6f, -1, 0.3f}, 1500.f, 35.f);
  v.stepVoxels = 2.f;
  views.push_back({"coarse-step", v});
  // Not typical: most of these rays see little of the bag, or the eye is inside it.
  RenderView inside = around({0, 1, 0}, 1.f, 90.f);
  inside.camera.eye = Vec3f{250, 280, 310};
  views.push_back({"inside", inside, false});
  views.push_back({"far-small", around({1, -1, 0.5f}, 20000.f, 40.f), false});
  views.push_back({"beyond-far-radius", around({1, -1, 0.5f}, 30000.f, 1.5f), false});
  views.push_back({"looking-away", around({0, -1, 0}, 1400.f, 40.f), false});
  views.back().view.camera.center = views.back().view.camera.eye * 2.f - Vec3f{300, 300, 300};
  return views;
}

TEST(WorkEstimate, BoundsTheSamplesOfVariedViews) {
  const auto cpu = makeCpuBackend(0);
  for (const View& c : variedViews()) {
    for (bool skipping : {false, true}) {
      for (bool shading : {false, true}) {
        RenderView view = c.view;
        view.emptySpaceSkipping = skipping;
        view.shading.enabled = shading ? 1 : 0;
        const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
        ImageRgba8 image;
        const RenderStats stats = cpu->render(bag(), frame, image);
        const RenderWork work = estimateRenderWork(frame, bag().volume);
        const std::string name = c.name + (skipping ? " skipping" : "") + (shading ? " shading" : "");
        EXPECT_LE(stats.samples, work.samples) << name;
        EXPECT_GE(quickSampleBound(frame, bag().volume), work.samples) << name;
        EXPECT_LE(work.rays, static_cast<std::uint64_t>(view.width) * view.height) << name;
        const double ratio =
            static_cast<double>(work.samples) / std::max<double>(1.0, static_cast<double>(stats.samples));
        std::printf("%-28s bound %10llu  samples %10llu  ratio %6.2f\n", name.c_str(),
                    static_cast<unsigned long long>(work.samples), static_cast<unsigned long long>(stats.samples),
                    ratio);
        if (c.typical && !skipping) {
          EXPECT_LE(ratio, kMaxLooseness) << name;
        }
        if (c.name == "looking-away") {
          EXPECT_EQ(work.rays, 0u) << "no ray of a camera looking away meets the volume";
          EXPECT_EQ(work.samples, 0u);
        }
      }
    }
  }
}

}  // namespace
}  // namespace unveil
