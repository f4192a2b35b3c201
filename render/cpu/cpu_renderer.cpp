// Tiled, multi-threaded execution of the per-pixel core on the CPU.
#include "render/cpu/cpu_renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "render/core/ray_march.h"
#include "render/volume/host_sampler.h"

namespace unveil {

namespace {
// Rounds to nearest like lround for the clamped, non-negative value, without a library call per channel.
std::uint8_t toByte(float v) { return static_cast<std::uint8_t>(std::clamp(v, 0.f, 1.f) * 255.f + 0.5f); }

struct TileWork {
  std::uint64_t samples = 0;
  std::uint64_t gradients = 0;
};

template <class Sampler>
TileWork renderTile(const RenderParams& params, const Sampler& sampler, int x0, int y0, int x1, int y1,
                    ImageRgba8& out) {
  TileWork work;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      std::uint32_t n = 0, g = 0;
      const Vec4f c = renderPixel(params, sampler, x, y, &n, &g);
      work.samples += n;
      work.gradients += g;
      std::uint8_t* px = out.at(x, y);
      px[0] = toByte(c.x);
      px[1] = toByte(c.y);
      px[2] = toByte(c.z);
      px[3] = toByte(c.w);
    }
  }
  return work;
}

template <class Sampler>
using TileFunction = TileWork (*)(const RenderParams&, const Sampler&, int, int, int, int, ImageRgba8&);

#if defined(__x86_64__) && defined(__GNUC__)
// The same tile with every call inlined and compiled for x86-64-v3 (AVX2, FMA, SSE4.1 rounding), chosen at run
// time. Functions left out of line stay generic, so a machine without these instructions never runs them.
template <class Sampler>
__attribute__((target("arch=x86-64-v3"), flatten)) TileWork renderTileX86V3(const RenderParams& params,
                                                                             const Sampler& sampler, int x0, int y0,
                                                                             int x1, int y1, ImageRgba8& out) {
  return renderTile(params, sampler, x0, y0, x1, y1, out);
}
#endif

template <class Sampler>
TileFunction<Sampler> tileFunctionFor(CpuCodePath path) {
#if defined(__x86_64__) && defined(__GNUC__)
  if (path == CpuCodePath::kBest && __builtin_cpu_supports("x86-64-v3")) return &renderTileX86V3<Sampler>;
#endif
  (void)path;
  return &renderTile<Sampler>;
}
}  // namespace

RenderStats CpuRenderer::render(const Volume& volume, const PreparedFrame& frame, ImageRgba8& out,
                                const CpuVolumeTables& tables, RowBand rows, const RenderControl& control) {
  for (const auto* table : {tables.clearDistances, tables.focusClearDistances}) {
    if (table != nullptr && table->size() != volume.voxelCount()) {
      throw std::invalid_argument("CpuRenderer: the cell distances belong to a volume of another size");
    }
  }
  if (tables.normals != nullptr && tables.normals->size() != volume.voxelCount()) {
    throw std::invalid_argument("CpuRenderer: the normals belong to a volume of another size");
  }
  const auto start = std::chrono::steady_clock::now();
  RenderParams params = frame.params;
  if (params.skip.enabled && tables.clearDistances != nullptr) {
    params.skip.cellDistance = tables.clearDistances->data();
    const auto* focus = tables.focusClearDistances != nullptr ? tables.focusClearDistances : tables.clearDistances;
    if (params.focusSkip.enabled) params.focusSkip.cellDistance = focus->data();
  }
  const int w = params.camera.width, h = params.camera.height;
  const RowBand band = rows.within(h);
  if (out.width != w || out.height != h) out = ImageRgba8(w, h);
  // The frame's own grid of tiles, cut to the band: the tiles of a band are those of the whole frame there.
  const int tilesX = (w + kTilePx - 1) / kTilePx;
  const int tileRow0 = band.y0 / kTilePx, tileRowEnd = (band.y1 + kTilePx - 1) / kTilePx;
  const int tileCount = band.rows() > 0 ? tilesX * (tileRowEnd - tileRow0) : 0;
  std::atomic<std::uint64_t> samples{0}, gradients{0}, pixels{0};
  std::atomic<int> stop{static_cast<int>(RenderStop::kNone)};
  withHostSampler(volume, [&](auto sampler) {
    if (tables.normals != nullptr) sampler.normals = tables.normals->data();
    const auto renderTileHere = tileFunctionFor<decltype(sampler)>(path_);
    pool_.parallelFor(tileCount, [&](int tile) {
      // Once told to stop, the remaining tiles return at once.
      if (stop.load(std::memory_order_relaxed) != static_cast<int>(RenderStop::kNone)) return;
      if (const RenderStop reason = control.stopReason(); reason != RenderStop::kNone) {
        stop.store(static_cast<int>(reason), std::memory_order_relaxed);
        return;
      }
      const int x0 = (tile % tilesX) * kTilePx;
      const int y0 = std::max((tileRow0 + tile / tilesX) * kTilePx, band.y0);
      const int x1 = std::min(x0 + kTilePx, w), y1 = std::min((tileRow0 + tile / tilesX + 1) * kTilePx, band.y1);
      const TileWork work = renderTileHere(params, sampler, x0, y0, x1, y1, out);
      samples.fetch_add(work.samples, std::memory_order_relaxed);
      gradients.fetch_add(work.gradients, std::memory_order_relaxed);
      pixels.fetch_add(static_cast<std::uint64_t>(x1 - x0) * (y1 - y0), std::memory_order_relaxed);
    });
  });
  RenderStats stats;
  stats.samples = samples.load();
  stats.gradients = gradients.load();
  stats.pixels = pixels.load();
  stats.renderMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  if (const auto reason = static_cast<RenderStop>(stop.load()); reason != RenderStop::kNone) {
    throw RenderCancelled(reason, stats);
  }
  return stats;
}

}  // namespace unveil
