// The CPU ray marcher's cost on the demo bag, for instruction counts under callgrind (repeatable on a busy machine)
// and for comparing images bit for bit between builds: one view, rendered on a chosen number of threads.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/image/image.h"

using namespace unveil;

namespace {

constexpr const char* kUsage = R"(usage: unveil_march_cost [--bag N] [--size WxH] [--lens off|tip|golden|auto|path]
       [--shading on|off] [--skipping on|off] [--step VOXELS] [--frames N] [--threads N] [--out FILE.png]
Renders the demo bag's default view on the CPU backend and prints the work done as one JSON line. Under
valgrind --tool=callgrind --toggle-collect='unveil::CpuRenderer::render*' the count covers the frames only.
)";

struct Options {
  int bag = 256;
  int width = 320, height = 180;
  std::string lens = "off";
  bool shading = false;
  bool skipping = true;
  float stepVoxels = 0.5f;
  int frames = 1;
  int threads = 1;
  std::string out;
};

// The lens variants: on the shuriken's visible tip as the benchmark has it (automatic standoff), as the golden
// image has it (everything explicit), picked at the tip (all automatic), and along two waypoints inside the bag.
LensSettings lensFor(const Options& o, const CameraSettings& camera) {
  LensSettings l;
  const CameraFrame cam = makeCameraFrame(camera.eye, camera.center, camera.up, camera.fovYDegrees, o.width, o.height);
  const DemoBagLayout layout = demoBagLayout();
  projectToScreen(cam, layout.visibleTip, l.centerPx);
  l.radiusPx = 0.25f * static_cast<float>(o.height);
  if (o.lens == "tip") {
    l.target = layout.visibleTip;
  } else if (o.lens == "golden") {
    l.radiusPx = 0.3f * static_cast<float>(o.height);
    l.target = layout.visibleTip;
    l.standoffMm = 40.f;
    l.yawDegrees = -14.f;
  } else if (o.lens == "path") {
    l.target = layout.shurikenCenter;
    l.standoffMm = 30.f;
    l.path = {layout.visibleTip + Vec3f{0, -120, 40}, layout.occludingMugCenter + Vec3f{60, -60, 0}};
  } else if (o.lens == "auto") {
    l.fovDegrees.reset();
  }
  return l;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    if (k == "--help" || k == "-h" || i + 1 >= argc) {
      std::fputs(kUsage, k == "--help" || k == "-h" ? stdout : stderr);
      return k == "--help" || k == "-h" ? 0 : 2;
    }
    const std::string v = argv[++i];
    if (k == "--bag") o.bag = std::stoi(v);
    else if (k == "--size") std::sscanf(v.c_str(), "%dx%d", &o.width, &o.height);
    else if (k == "--lens") o.lens = v;
    else if (k == "--shading") o.shading = v == "on";
    else if (k == "--skipping") o.skipping = v == "on";
    else if (k == "--step") o.stepVoxels = std::stof(v);
    else if (k == "--frames") o.frames = std::max(1, std::stoi(v));
    else if (k == "--threads") o.threads = std::max(1, std::stoi(v));
    else if (k == "--out") o.out = v;
    else {
      std::fputs(kUsage, stderr);
      return 2;
    }
  }
  const LoadedVolume bag("demo", makeDemoBag(o.bag));
  RenderView view;
  view.width = o.width;
  view.height = o.height;
  view.camera = demoBagDefaultCamera();
  view.shading.enabled = o.shading ? 1 : 0;
  view.emptySpaceSkipping = o.skipping;
  view.stepVoxels = o.stepVoxels;
  if (o.lens != "off") view.lens = lensFor(o, view.camera);
  const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, view);
  const auto backend = makeCpuBackend(o.threads);
  ImageRgba8 image;
  RenderStats stats;
  double ms = 0.0;
  for (int i = 0; i < o.frames; ++i) {
    const auto start = std::chrono::steady_clock::now();
    stats = backend->render(bag, frame, image);
    ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  }
  if (!o.out.empty()) writeImageFile(o.out, image);
  std::printf("{\"bag\":%d,\"width\":%d,\"height\":%d,\"lens\":\"%s\",\"shading\":%s,\"skipping\":%s,\"step\":%g,"
              "\"frames\":%d,\"threads\":%d,\"msPerFrame\":%.3f,\"samples\":%llu,\"gradients\":%llu}\n",
              o.bag, o.width, o.height, o.lens.c_str(), o.shading ? "true" : "false", o.skipping ? "true" : "false",
              static_cast<double>(o.stepVoxels), o.frames, o.threads, ms / o.frames,
              static_cast<unsigned long long>(stats.samples), static_cast<unsigned long long>(stats.gradients));
  return 0;
}
