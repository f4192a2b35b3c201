// Probe: per-tile sample and gradient counts of the render bench's demo frame, marched as the GPU marches it.
#include <algorithm>
#include <cstdio>
#include <thread>
#include <vector>

#include "app/volume_source.h"
#include "render/backend.h"
#include "render/core/ray_march.h"
#include "render/demo/demo_bag.h"
#include "render/frame.h"
#include "render/volume/host_sampler.h"

using namespace unveil;

int main(int argc, char** argv) {
  const int w = argc > 1 ? std::atoi(argv[1]) : 1280, h = argc > 2 ? std::atoi(argv[2]) : 720;
  const bool lens = argc > 3 ? std::atoi(argv[3]) != 0 : true;
  LoadedVolume volume("probe", openVolumeSource("demo:512"));
  RenderView view;
  view.width = w;
  view.height = h;
  view.camera = demoBagDefaultCamera();
  view.shading.enabled = 1;
  view.emptySpaceSkipping = true;
  if (lens) {
    LensSettings l;
    const CameraFrame cam = makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up, view.camera.fovYDegrees, w, h);
    projectToScreen(cam, demoBagLayout().visibleTip, l.centerPx);
    l.radiusPx = 0.25f * h;
    l.target = demoBagLayout().visibleTip;
    view.lens = l;
  }
  PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
  RenderParams p = frame.params;
  p.transferFunction.entries = frame.lut.data();
  p.focusTransferFunction.entries = frame.focusLut.empty() ? frame.lut.data() : frame.focusLut.data();
  if (p.skip.enabled) p.skip.occupied = frame.occupied->data();
  if (p.focusSkip.enabled) p.focusSkip.occupied = frame.focusOccupied ? frame.focusOccupied->data() : p.skip.occupied;
  p.skip.cellDistance = nullptr;
  p.focusSkip.cellDistance = nullptr;
  std::vector<std::uint32_t> samples(static_cast<std::size_t>(w) * h), grads(samples.size());
  withHostSampler(volume.volume, [&](auto sampler) {
    std::vector<std::thread> threads;
    const int n = 2;
    for (int t = 0; t < n; ++t)
      threads.emplace_back([&, t] {
        for (int y = t; y < h; y += n)
          for (int x = 0; x < w; ++x) {
            std::uint32_t s = 0, g = 0;
            renderPixel(p, sampler, x, y, &s, &g);
            samples[y * w + x] = s;
            grads[y * w + x] = g;
          }
      });
    for (auto& t : threads) t.join();
  });
  // Per 16x8 tile: the max samples of a pixel and the max gradients.
  struct Tile { int tx, ty; std::uint32_t maxS, maxG; double meanS; };
  std::vector<Tile> tiles;
  for (int ty = 0; ty < (h + 7) / 8; ++ty)
    for (int tx = 0; tx < (w + 15) / 16; ++tx) {
      Tile t{tx, ty, 0, 0, 0};
      int c = 0;
      for (int y = ty * 8; y < std::min(h, ty * 8 + 8); ++y)
        for (int x = tx * 16; x < std::min(w, tx * 16 + 16); ++x) {
          t.maxS = std::max(t.maxS, samples[y * w + x]);
          t.maxG = std::max(t.maxG, grads[y * w + x]);
          t.meanS += samples[y * w + x];
          ++c;
        }
      t.meanS /= c;
      tiles.push_back(t);
    }
  std::sort(tiles.begin(), tiles.end(), [](const Tile& a, const Tile& b) { return a.maxS > b.maxS; });
  double total = 0;
  for (auto s : samples) total += s;
  std::printf("%dx%d lens %d: mean samples a pixel %.1f, tiles %zu\n", w, h, lens, total / samples.size(), tiles.size());
  for (int i = 0; i < 12; ++i)
    std::printf("tile %d,%d max samples %u gradients %u mean %.1f\n", tiles[i].tx, tiles[i].ty, tiles[i].maxS, tiles[i].maxG, tiles[i].meanS);
  std::printf("lens center %.1f %.1f\n", lens ? view.lens->centerPx.x : 0.f, lens ? view.lens->centerPx.y : 0.f);
}
