// Where a frame's work is: each tile's dearest ray (samples and gradients) on the host, marched as the card marches
// it (a brick lookup a sample) or with the CPU's cell distances, for the render benchmark's view of a volume.
#include <algorithm>
#include <charconv>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/volume_source.h"
#include "render/backend.h"
#include "render/core/ray_march.h"
#include "render/demo/demo_bag.h"
#include "render/frame.h"
#include "render/volume/host_sampler.h"
#include "render/volume/skip_grid.h"

using namespace unveil;

namespace {

constexpr const char* kUsage = R"(usage: unveil_tile_cost [--volume demo:512|FILE] [--size 1280x720] [--lens on|off]
       [--tile 16x8] [--cell-distances on|off] [--top N] [--threads N]
Marches every pixel of the render benchmark's view (unveil_render_bench: the demo bag's default camera, the lens on
the shuriken's visible tip, radius a quarter of the height; shading and skipping on) and prints one JSON line: the
frame's samples and gradients per pixel, and the N tiles (default 12) whose dearest ray takes the most samples,
each with that ray's samples and gradients and the tile's mean. Without cell distances (the default) the samples
are those the CUDA kernel takes (every sample of an occupied brick); with them, the CPU backend's.
)";

constexpr int kMaxTop = 1000000;  // tiles listed at most
constexpr int kMaxThreads = 256;

struct Options {
  std::string volume = "demo:512";
  int width = 1280, height = 720;
  bool lens = true;
  int tileW = 16, tileH = 8;
  bool cellDistances = false;
  int top = 12;
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
};

// A whole number in [lo, hi], the whole text of it.
bool parseCount(const std::string& text, int lo, int hi, int& out) {
  int v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc{} || end != text.data() + text.size() || v < lo || v > hi) return false;
  out = v;
  return true;
}

bool parseSize(const std::string& text, int& w, int& h) {
  return std::sscanf(text.c_str(), "%dx%d", &w, &h) == 2 && w > 0 && h > 0 && w <= 16384 && h <= 16384;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    if (k == "--help" || k == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "%s needs a value\n%s", k.c_str(), kUsage);
      return 2;
    }
    const std::string v = argv[++i];
    bool ok = true;
    if (k == "--volume") o.volume = v;
    else if (k == "--size") ok = parseSize(v, o.width, o.height);
    else if (k == "--tile") ok = parseSize(v, o.tileW, o.tileH);
    else if (k == "--lens") ok = (v == "on" || v == "off") && ((o.lens = v == "on"), true);
    else if (k == "--cell-distances") ok = (v == "on" || v == "off") && ((o.cellDistances = v == "on"), true);
    else if (k == "--top") ok = parseCount(v, 0, kMaxTop, o.top);
    else if (k == "--threads") ok = parseCount(v, 1, kMaxThreads, o.threads);
    else ok = false;
    if (!ok) {
      std::fprintf(stderr, "bad option %s %s\n%s", k.c_str(), v.c_str(), kUsage);
      return 2;
    }
  }
  const LoadedVolume volume("tile-cost", openVolumeSource(o.volume));
  const bool demo = volume.volume.provenance.format == "demo";
  RenderView view;
  view.width = o.width;
  view.height = o.height;
  view.camera = demo ? demoBagDefaultCamera()
                     : CameraSettings{volume.volume.extentMm() * 0.5f +
                                          normalize(Vec3f{0.4f, -1.f, 0.5f}) * (1.9f * length(volume.volume.extentMm())),
                                      volume.volume.extentMm() * 0.5f, Vec3f{0, 0, 1}, 40.f};
  view.shading.enabled = 1;
  view.emptySpaceSkipping = true;
  if (o.lens) {
    LensSettings l;
    const CameraFrame cam =
        makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up, view.camera.fovYDegrees, o.width, o.height);
    const Vec3f target = demo ? demoBagLayout().visibleTip : volume.volume.extentMm() * 0.5f;
    projectToScreen(cam, target, l.centerPx);
    l.target = target;
    l.radiusPx = 0.25f * static_cast<float>(o.height);
    view.lens = l;
  }
  const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
  RenderParams params = frame.params;
  std::shared_ptr<const std::vector<std::uint8_t>> distances, focusDistances;
  if (o.cellDistances && params.skip.enabled) {
    distances = volume.clearDistances(clearCellLevel(params.transferFunction.visibleFrom));
    focusDistances = volume.clearDistances(clearCellLevel(params.focusTransferFunction.visibleFrom));
    params.skip.cellDistance = distances->data();
    if (params.focusSkip.enabled) params.focusSkip.cellDistance = focusDistances->data();
  }
  const int w = o.width, h = o.height;
  std::vector<std::uint32_t> samples(static_cast<std::size_t>(w) * h), gradients(samples.size());
  withHostSampler(volume.volume, [&](const auto& sampler) {
    std::vector<std::thread> threads;
    for (int t = 0; t < o.threads; ++t) {
      threads.emplace_back([&, t] {
        for (int y = t; y < h; y += o.threads)
          for (int x = 0; x < w; ++x) {
            const std::size_t i = static_cast<std::size_t>(y) * w + x;
            renderPixel(params, sampler, x, y, &samples[i], &gradients[i]);
          }
      });
    }
    for (std::thread& t : threads) t.join();
  });
  struct Tile {
    int x, y;
    std::uint32_t samples = 0, gradients = 0;  // of the tile's dearest ray
    double meanSamples = 0;
  };
  std::vector<Tile> tiles;
  double totalSamples = 0, totalGradients = 0;
  for (int ty = 0; ty * o.tileH < h; ++ty) {
    for (int tx = 0; tx * o.tileW < w; ++tx) {
      Tile t{tx, ty};
      int n = 0;
      for (int y = ty * o.tileH; y < std::min(h, (ty + 1) * o.tileH); ++y) {
        for (int x = tx * o.tileW; x < std::min(w, (tx + 1) * o.tileW); ++x) {
          const std::size_t i = static_cast<std::size_t>(y) * w + x;
          if (samples[i] > t.samples) {
            t.samples = samples[i];
            t.gradients = gradients[i];
          }
          t.meanSamples += samples[i];
          ++n;
        }
      }
      totalSamples += t.meanSamples;
      t.meanSamples /= n;
      tiles.push_back(t);
    }
  }
  for (const std::uint32_t g : gradients) totalGradients += g;
  std::sort(tiles.begin(), tiles.end(), [](const Tile& a, const Tile& b) { return a.samples > b.samples; });
  nlohmann::json top = nlohmann::json::array();
  for (int i = 0; i < o.top && i < static_cast<int>(tiles.size()); ++i) {
    top.push_back({{"tile", {tiles[i].x, tiles[i].y}}, {"samples", tiles[i].samples}, {"gradients", tiles[i].gradients},
                   {"tileMeanSamples", tiles[i].meanSamples}});
  }
  const double pixels = static_cast<double>(w) * h;
  std::printf("%s\n", nlohmann::json{{"volume", o.volume}, {"width", w}, {"height", h}, {"lens", o.lens},
                                     {"tile", {o.tileW, o.tileH}}, {"cellDistances", o.cellDistances},
                                     {"samplesPerPixel", totalSamples / pixels},
                                     {"gradientsPerPixel", totalGradients / pixels}, {"dearestTiles", top}}
                          .dump()
                          .c_str());
  return 0;
}
