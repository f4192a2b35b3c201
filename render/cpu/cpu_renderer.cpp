// Tiled, multi-threaded execution of the per-pixel core on the CPU.
#include "render/cpu/cpu_renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>

#include "render/core/ray_march.h"
#include "render/cpu/cpu_sampler.h"

namespace unveil {

namespace {
std::uint8_t toByte(float v) { return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.f, 1.f) * 255.f)); }
}  // namespace

RenderStats CpuRenderer::render(const Volume& volume, const PreparedFrame& frame, ImageRgba8& out) {
  const auto start = std::chrono::steady_clock::now();
  const RenderParams& params = frame.params;
  const int w = params.camera.width, h = params.camera.height;
  if (out.width != w || out.height != h) out = ImageRgba8(w, h);
  const int tilesX = (w + kTilePx - 1) / kTilePx, tilesY = (h + kTilePx - 1) / kTilePx;
  std::atomic<std::uint64_t> samples{0}, gradients{0};
  withCpuSampler(volume, [&](const auto& sampler) {
    pool_.parallelFor(tilesX * tilesY, [&](int tile) {
      const int x0 = (tile % tilesX) * kTilePx, y0 = (tile / tilesX) * kTilePx;
      std::uint64_t tileSamples = 0, tileGradients = 0;
      for (int y = y0; y < std::min(y0 + kTilePx, h); ++y) {
        for (int x = x0; x < std::min(x0 + kTilePx, w); ++x) {
          std::uint32_t n = 0, g = 0;
          const Vec4f c = renderPixel(params, sampler, x, y, &n, &g);
          tileSamples += n;
          tileGradients += g;
          std::uint8_t* px = out.at(x, y);
          px[0] = toByte(c.x);
          px[1] = toByte(c.y);
          px[2] = toByte(c.z);
          px[3] = toByte(c.w);
        }
      }
      samples.fetch_add(tileSamples, std::memory_order_relaxed);
      gradients.fetch_add(tileGradients, std::memory_order_relaxed);
    });
  });
  RenderStats stats;
  stats.samples = samples.load();
  stats.gradients = gradients.load();
  stats.renderMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace unveil
