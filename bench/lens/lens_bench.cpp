// Lens path benchmark: the share of the target the lens shows over an orbit, automatic path against the straight
// axis, for the whole gap scene family (table); the search's cost on the CPU (search) and on the card (gpu); and
// the before/after pictures for docs/lens.md (images).
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/demo/gap_scenes.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/lens/lens_auto.h"
#include "render/lens/lens_path.h"
#include "render/lens/lens_path_grid.h"
#include "render/cpu/cpu_renderer.h"
#if defined(UNVEIL_HAVE_CUDA)
#include "render/cuda/cuda_benchmarks.h"
#endif

using namespace unveil;

namespace {

constexpr const char* kUsage = R"(usage: unveil_lens_bench table [--size N] [--image PX] [--radius PX]
       unveil_lens_bench search [--repeats N]
       unveil_lens_bench gpu [--device N] [--repeats N]
       unveil_lens_bench resolve [--size N] [--width PX] [--height PX] [--repeats N]
       unveil_lens_bench images DIR
table:  visible share per orbit step (automatic path / straight axis) for every scene kind, 1-3 layers and
        three views; defaults 96 voxels, 192 px images, a lens of 54 px.
search: the search's cost on the CPU (wall clock and this thread's CPU time, medians) on gap scenes, two
        offset holes and the demo bag at 1920x1080, 20 degrees of yaw after the pick, the kept gap ignored; and
        chooseLensPath's with the gap kept (what a session pays per camera change).
gpu:    the same grids solved on the card: its time per solve and whether the fields equal the CPU's.
resolve: the lens's automatic standoff and field of view (resolveLens, what a session pays on the CPU at most
        every lensResolveInterval while the camera moves) on the demo bag (default 512^3, 1280x720), the lens
        opened where the load generator opens it (battery, shuriken tip), then orbited: CPU ms (median), without
        and with the volume's cache of grown regions (what a session has), the region's own cost, the standoff
        and the fov found (equal either way, or the bench fails).
images: before/after pictures (at the pick, then 15 degrees of yaw: straight axis, automatic path).
)";

double cpuMs() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

double wallMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

const char* viewName(int i) { return i == 0 ? "side" : (i == 1 ? "above" : "angle"); }
Vec3f viewDirection(int i) {
  if (i == 0) return {0.f, -1.f, 0.f};
  if (i == 1) return {0.f, 0.f, 1.f};
  return normalize(Vec3f{1.f, -1.f, 0.7f});
}

const GapSceneKind kKinds[] = {GapSceneKind::kCylindersAroundStar, GapSceneKind::kSphereLayers,
                               GapSceneKind::kBottlesAroundBlade};

int argInt(int argc, char** argv, const char* name, int fallback) {
  for (int i = 2; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], name) == 0) return std::atoi(argv[i + 1]);
  return fallback;
}

int table(int argc, char** argv) {
  GapOrbitSettings settings;
  const int size = argInt(argc, argv, "--size", 96);
  settings.width = settings.height = argInt(argc, argv, "--image", 192);
  settings.lensRadiusPx = static_cast<float>(argInt(argc, argv, "--radius", 54));
  std::printf("Visible share of the target in the lens, automatic path / straight axis (%d^3 voxels, %dx%d px, lens "
              "radius %.0f px, gap radius 2.5 voxels).\n\n",
              size, settings.width, settings.height, settings.lensRadiusPx);
  std::printf("| scene | layers | view | yaw 0 | yaw 5 | yaw 10 | yaw 15 | yaw 20 | pitch 5 | pitch 10 | pitch 15 | pitch 20 | min auto | min straight |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  float worstAuto = 1.f;
  int straightLost = 0, steps = 0;
  std::vector<double> chooseMs;
  for (GapSceneKind kind : kKinds)
    for (int layers = 1; layers <= 3; ++layers)
      for (int view = 0; view < 3; ++view) {
        GapSceneSpec spec;
        spec.kind = kind;
        spec.layers = layers;
        spec.viewDirection = viewDirection(view);
        spec.sizeVoxels = size;
        const GapScene scene = makeGapScene(spec);
        const GapOrbitResult orbit = measureGapOrbit(scene, settings);
        std::printf("| %s | %d | %s |", gapSceneKindName(kind), layers, viewName(view));
        float minAuto = 1.f, minStraight = 1.f;
        for (const GapOrbitStep& s : orbit.steps) {
          std::printf(" %.2f / %.2f |", s.autoShare, s.straightShare);
          minAuto = std::min(minAuto, s.autoShare);
          minStraight = std::min(minStraight, s.straightShare);
          chooseMs.push_back(s.chooseMs);
          ++steps;
          if (s.straightShare < 0.5f) ++straightLost;
        }
        std::printf(" %.2f | %.2f |\n", minAuto, minStraight);
        std::fflush(stdout);
        worstAuto = std::min(worstAuto, minAuto);
      }
  std::printf("\nWorst automatic share %.3f; the straight axis below 0.5 at %d of %d steps; chooseLensPath median "
              "%.2f ms, largest %.2f ms (wall clock).\n",
              worstAuto, straightLost, steps, median(chooseMs), *std::max_element(chooseMs.begin(), chooseMs.end()));
  return 0;
}

// One search case: a volume, a target, an eye; the kept gap ignored so that the grid search runs.
struct SearchCase {
  std::string name;
  LoadedVolume* volume;
  TransferFunction transferFunction;
  Vec3f eyeMm;
  Vec3f targetMm;
  LensGap gap;  // kept at the pick, where there was one: chooseLensPath then takes it instead of searching
};

Volume twoHoles(int n) {
  Volume v(VoxelType::kUint16, Vec3i{n, n, n}, Vec3f{1.f, 1.f, 1.f});
  v.setValueRange(0.f, 65535.f);
  const float c = 0.5f * static_cast<float>(n), s = static_cast<float>(n);
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec3f p{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, static_cast<float>(z) + 0.5f};
        bool solid = length(p - Vec3f{c, 0.66f * s, c}) < 0.1f * s;
        if (p.y > 0.2f * s && p.y < 0.2f * s + 3.f && std::hypot(p.x - c - 0.25f * s, p.z - c) > 3.5f) solid = true;
        if (p.y > 0.42f * s && p.y < 0.42f * s + 3.f && std::hypot(p.x - c + 0.22f * s, p.z - c) > 3.5f) solid = true;
        if (solid) v.setRaw(x, y, z, 50000.f);
      }
  return v;
}

TransferFunction opaque() {
  const Vec4f color{1.f, 0.8f, 0.5f, 0.9f};
  return {{{0.f, Vec4f{0, 0, 0, 0}}, {0.39f, Vec4f{0, 0, 0, 0}}, {0.4f, color}, {1.f, color}}};
}

// Volumes live here for the whole run; cases point at them.
struct SearchCases {
  std::vector<std::unique_ptr<LoadedVolume>> volumes;
  std::vector<SearchCase> cases;
};

SearchCases searchCases() {
  SearchCases out;
  // Gap scenes at 128^3, 20 degrees of yaw after the pick.
  GapOrbitSettings settings;
  settings.yawDegrees = {0.f};
  settings.pitchDegrees = {};
  settings.straightToo = false;
  settings.width = settings.height = 256;
  settings.lensRadiusPx = 72.f;
  const std::pair<GapSceneKind, int> gapCases[] = {{GapSceneKind::kCylindersAroundStar, 1},
                                                  {GapSceneKind::kSphereLayers, 3},
                                                  {GapSceneKind::kBottlesAroundBlade, 2}};
  for (const auto& [kind, layers] : gapCases) {
    GapSceneSpec spec;
    spec.kind = kind;
    spec.layers = layers;
    spec.sizeVoxels = 128;
    const GapScene scene = makeGapScene(spec);
    const GapOrbitResult opened = measureGapOrbit(scene, settings);
    out.volumes.push_back(std::make_unique<LoadedVolume>(gapSceneKindName(kind), scene.withTarget));
    out.cases.push_back({std::string(gapSceneKindName(kind)) + "-128-layers" + std::to_string(layers),
                         out.volumes.back().get(), scene.transferFunction, orbitAboutCenter(scene.camera, 20.f, 0.f).eye,
                         opened.targetMm, opened.gap});
  }
  out.volumes.push_back(std::make_unique<LoadedVolume>("two-holes", twoHoles(128)));
  out.cases.push_back({"two-offset-holes-128", out.volumes.back().get(), opaque(), Vec3f{64, -300, 64},
                       Vec3f{64, 0.66f * 128.f - 13.5f, 64}, {}});
  // The demo bag at 1920x1080: a pick on the shuriken's visible tip, then 20 degrees of yaw.
  out.volumes.push_back(std::make_unique<LoadedVolume>("demo", makeDemoBag(256)));
  RenderView view;
  view.width = 1920;
  view.height = 1080;
  view.camera = demoBagDefaultCamera();
  LensSettings lens;
  projectToScreen(makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up, view.camera.fovYDegrees, 1920, 1080),
                  demoBagLayout().visibleTip, lens.centerPx);
  view.lens = lens;
  const Vec3f target = *resolveLens(out.volumes.back()->volume, view).settings.target;
  out.cases.push_back({"demo-bag-256-1080p", out.volumes.back().get(), view.transferFunction,
                       orbitAboutCenter(view.camera, 20.f, 0.f).eye, target,
                       findLensGap(*out.volumes.back(), view.transferFunction, view.camera.eye, target)});
  return out;
}

LensPathProbe probeFor(const SearchCase& c) {
  return makeLensPathProbe(c.volume->volume, &c.volume->ranges, bakeTransferFunction(c.transferFunction), c.targetMm,
                           normalize(c.targetMm - c.eyeMm));
}

int search(int argc, char** argv) {
  const int repeats = std::max(1, argInt(argc, argv, "--repeats", 5));
  SearchCases cases = searchCases();
  std::printf("| case | search result | waypoints | cells (cell voxels) | settled | probe ms (CPU) | search ms (wall) | search ms (CPU) | chooseLensPath | chooseLensPath ms (CPU) |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
  for (const SearchCase& c : cases.cases) {
    std::vector<double> wall, cpu, probeCpu, chooseCpu;
    LensPath last;
    LensPathKind chosen = LensPathKind::kStraight;
    for (int r = 0; r < repeats; ++r) {
      double c0 = cpuMs();
      const LensPathProbe probe = probeFor(c);
      probeCpu.push_back(cpuMs() - c0);
      const double w0 = wallMs();
      c0 = cpuMs();
      last = searchLensPath(probe, c.eyeMm, c.targetMm, cpuLensPathGridSolver(c.volume->volume));
      cpu.push_back(cpuMs() - c0);
      wall.push_back(wallMs() - w0);
      LensPathRequest request;
      request.eyeMm = c.eyeMm;
      request.targetMm = c.targetMm;
      request.gap = c.gap;
      c0 = cpuMs();
      chosen = chooseLensPath(*c.volume, c.transferFunction, request).kind;
      chooseCpu.push_back(cpuMs() - c0);
    }
    std::printf("| %s | %s | %zu | %u (%d) | %llu | %.2f | %.2f | %.2f | %s | %.2f |\n", c.name.c_str(),
                lensPathKindName(last.kind), last.waypoints.size(), last.search.cells, last.search.cellVoxels,
                static_cast<unsigned long long>(last.search.work), median(probeCpu), median(wall), median(cpu),
                lensPathKindName(chosen), median(chooseCpu));
    std::fflush(stdout);
  }
  return 0;
}

// Where the load generator's scripts pick (bench/loadgen/loadgen_session.cpp): a share of a 4:3 picture's
// width and the height, centred in wider pictures.
struct ScreenTarget {
  const char* name;
  double x, y;
};
constexpr ScreenTarget kScreenTargets[] = {{"battery", 0.66, 0.533}, {"shuriken", 475.0 / 800.0, 319.0 / 600.0}};

int resolve(int argc, char** argv) {
  const int size = argInt(argc, argv, "--size", 512);
  const int width = argInt(argc, argv, "--width", 1280);
  const int height = argInt(argc, argv, "--height", 720);
  const int repeats = std::max(1, argInt(argc, argv, "--repeats", 5));
  const Volume bag = makeDemoBag(size);
  TargetRegionCache regions;
  std::printf("resolveLens on the demo bag, %d^3, %dx%d (CPU ms, median of %d)\n\n", size, width, height, repeats);
  std::printf("| target | orbit | resolve ms (CPU) | of which the region, ms | resolve ms, region kept | region box, voxels | truncated | standoff mm | fov degrees |\n");
  std::printf("|---|---:|---:|---:|---:|---|---|---:|---:|\n");
  for (const ScreenTarget& t : kScreenTargets) {
    RenderView view;
    view.width = width;
    view.height = height;
    view.camera = demoBagDefaultCamera();
    LensSettings lens;
    lens.centerPx = {static_cast<float>(std::round(0.5 * width + (t.x - 0.5) * (4.0 / 3.0) * height)),
                     static_cast<float>(std::round(height * t.y))};
    view.lens = lens;
    const Vec3f target = *resolveLens(bag, view).settings.target;
    for (float orbit : {0.f, 10.f, 20.f, 40.f}) {
      RenderView turned = view;
      turned.camera = orbitAboutCenter(view.camera, orbit, 0.f);
      turned.lens->target = target;
      std::vector<double> cpu, cachedCpu;
      ResolvedLens resolved;
      for (int r = 0; r < repeats; ++r) {
        double c0 = cpuMs();
        resolved = resolveLens(bag, turned);
        cpu.push_back(cpuMs() - c0);
        // As a session resolves: the volume's cache holds the region since the pick (or the orbit before).
        c0 = cpuMs();
        const ResolvedLens cached = resolveLens(bag, turned, &regions);
        cachedCpu.push_back(cpuMs() - c0);
        if (*cached.settings.standoffMm != *resolved.settings.standoffMm ||
            *cached.settings.fovDegrees != *resolved.settings.fovDegrees) {
          std::fprintf(stderr, "the cached region gave another lens\n");
          return 1;
        }
      }
      const std::vector<Vec4f> lut = bakeTransferFunction(view.transferFunction);
      std::vector<double> regionCpu;
      TargetRegion region;
      for (int r = 0; r < repeats; ++r) {
        const double c0 = cpuMs();
        region = growTargetRegion(bag, lut, target, normalize(target - turned.camera.eye));
        regionCpu.push_back(cpuMs() - c0);
      }
      std::printf("| %s | %.0f | %.2f | %.2f | %.2f | %dx%dx%d | %s | %.1f | %.1f |\n", t.name, orbit, median(cpu),
                  median(regionCpu), median(cachedCpu), region.size.x,
                  region.size.y, region.size.z, region.truncated ? "yes" : "no", *resolved.settings.standoffMm,
                  *resolved.settings.fovDegrees);
      std::fflush(stdout);
    }
  }
  return 0;
}

int gpu(int argc, char** argv) {
#if defined(UNVEIL_HAVE_CUDA)
  if (!cudaBackendAvailable()) {
    std::fputs("no CUDA device\n", stderr);
    return 1;
  }
  const int device = argInt(argc, argv, "--device", 0);
  const int repeats = std::max(2, argInt(argc, argv, "--repeats", 20));
  SearchCases cases = searchCases();
  auto backend = makeCudaBackend(device);
  std::printf("| case | grid | cells (cell voxels) | card ms per solve (median) | rounds | fields equal | search ms, card solving (wall) | search ms, CPU solving (wall) |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  for (const SearchCase& c : cases.cases) {
    const LensPathProbe probe = probeFor(c);
    for (float widen : {1.f, LensPathGridLimits::kRetryWiden}) {
      const LensPathGridProblem problem = makeLensPathGridProblem(probe, c.eyeMm, c.targetMm, widen);
      LensPathGridField field;
      const std::vector<CudaPathTiming> timings = timeLensPathGrid(*c.volume, device, problem, repeats, field);
      std::vector<double> ms;
      for (std::size_t i = 1; i < timings.size(); ++i) ms.push_back(timings[i].deviceMs);  // the first warms up
      const LensPathGridField cpu = solveLensPathGridCpu(c.volume->volume, problem);
      const bool equal = cpu.levels == field.levels && cpu.multipliers == field.multipliers &&
                         cpu.goalCost == field.goalCost && tracePathCells(problem, cpu) == tracePathCells(problem, field);
      std::vector<double> onCard, onCpu;
      for (int r = 0; r < std::min(repeats, 5); ++r) {
        double w0 = wallMs();
        searchLensPath(probe, c.eyeMm, c.targetMm, lensPathGridSolverOn(*backend, *c.volume));
        onCard.push_back(wallMs() - w0);
        w0 = wallMs();
        searchLensPath(probe, c.eyeMm, c.targetMm, cpuLensPathGridSolver(c.volume->volume));
        onCpu.push_back(wallMs() - w0);
      }
      std::printf("| %s | widen %.0f | %u (%d) | %.3f | %d | %s | %.2f | %.2f |\n", c.name.c_str(), widen,
                  problem.cellCount(), problem.grid.cellVoxels, median(ms), timings.back().rounds, equal ? "yes" : "NO",
                  median(onCard), median(onCpu));
      std::fflush(stdout);
    }
  }
  return 0;
#else
  (void)argc;
  (void)argv;
  std::fputs("this build has no CUDA backend\n", stderr);
  return 1;
#endif
}

// Three panels side by side: at the pick, then 15 degrees of yaw with the straight axis and with the automatic path.
int images(int argc, char** argv) {
  if (argc < 3) {
    std::fputs(kUsage, stderr);
    return 2;
  }
  const std::string dir = argv[2];
  GapOrbitSettings settings;
  settings.width = settings.height = 320;
  settings.lensRadiusPx = 96.f;
  settings.yawDegrees = {0.f};
  settings.pitchDegrees = {};
  settings.straightToo = false;
  const std::pair<GapSceneSpec, std::string> scenes[] = {
      {GapSceneSpec{GapSceneKind::kCylindersAroundStar, 1, Vec3f{0, -1, 0}, 128, 2.5f}, "lens-path-cylinders-star.png"},
      {GapSceneSpec{GapSceneKind::kSphereLayers, 3, normalize(Vec3f{1.f, -1.f, 0.7f}), 128, 2.5f}, "lens-path-sphere-layers.png"},
      {GapSceneSpec{GapSceneKind::kBottlesAroundBlade, 2, Vec3f{0, 0, 1}, 128, 2.5f}, "lens-path-bottles-blade.png"}};
  constexpr float kYaw = 15.f;
  constexpr int kGapPx = 4;
  CpuRenderer renderer;
  for (const auto& [spec, file] : scenes) {
    const GapScene scene = makeGapScene(spec);
    const GapOrbitResult opened = measureGapOrbit(scene, settings);
    LensPathRequest request;
    request.eyeMm = orbitAboutCenter(scene.camera, kYaw, 0.f).eye;
    request.targetMm = opened.targetMm;
    request.gap = opened.gap;
    const LensPath path = chooseLensPath(scene.withTarget, nullptr, scene.transferFunction, request);
    const RenderView views[3] = {gapOrbitView(scene, settings, opened.targetMm, 0.f, 0.f, {}),
                                 gapOrbitView(scene, settings, opened.targetMm, kYaw, 0.f, {}),
                                 gapOrbitView(scene, settings, opened.targetMm, kYaw, 0.f, path.waypoints)};
    const BrickRanges ranges = computeBrickRanges(scene.withTarget);
    ImageRgba8 sheet(3 * settings.width + 2 * kGapPx, settings.height);
    for (std::size_t i = 0; i < sheet.pixels.size(); i += 4) {
      sheet.pixels[i] = sheet.pixels[i + 1] = sheet.pixels[i + 2] = 255;
      sheet.pixels[i + 3] = 255;
    }
    for (int k = 0; k < 3; ++k) {
      ImageRgba8 panel;
      renderer.render(scene.withTarget, prepareFrame(scene.withTarget, &ranges, views[k]), panel);
      for (int y = 0; y < panel.height; ++y)
        for (int x = 0; x < panel.width; ++x) std::memcpy(sheet.at(x + k * (settings.width + kGapPx), y), panel.at(x, y), 4);
    }
    writeImageFile(dir + "/" + file, sheet);
    std::printf("%s: %s path with %zu waypoint(s)\n", file.c_str(), lensPathKindName(path.kind), path.waypoints.size());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0) {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  try {
    const std::string mode = argv[1];
    if (mode == "table") return table(argc, argv);
    if (mode == "search") return search(argc, argv);
    if (mode == "gpu") return gpu(argc, argv);
    if (mode == "resolve") return resolve(argc, argv);
    if (mode == "images") return images(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_lens_bench: %s\n", e.what());
    return 1;
  }
  std::fputs(kUsage, stderr);
  return 2;
}
