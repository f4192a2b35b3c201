// Tiled, multi-threaded execution of the per-pixel core on the CPU.
#include "render/cpu/cpu_renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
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

// Pixels [x0, x1) x [y0, y1).
struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool contains(int x, int y) const { return x >= x0 && x < x1 && y >= y0 && y < y1; }
};

// Pixels farther than this outside the box's projected corners are known to miss it; the margin covers the
// rounding of the projection against that of the ray's slab test.
constexpr float kFootprintMarginPx = 2.f;

// The pixels whose rays may meet the volume's box: the rectangle around its eight corners on screen, widened by
// kFootprintMarginPx. A straight ray through a pixel outside it misses the box (the box is convex and wholly in
// front of the eye, so its picture is the hull of its corners' pictures) and computeRayPath would leave it
// unmarched; such pixels are the background, as renderPixel gives them, without a ray. The whole frame when the
// lens bends rays or a corner is not in front of the eye.
PixelRect boxFootprint(const RenderParams& p) {
  const PixelRect all{0, 0, p.camera.width, p.camera.height};
  if (p.lens.enabled) return all;
  float loX = INFINITY, loY = INFINITY, hiX = -INFINITY, hiY = -INFINITY;
  for (int i = 0; i < 8; ++i) {
    const Vec3f corner{(i & 1) ? p.boxMax.x : 0.f, (i & 2) ? p.boxMax.y : 0.f, (i & 4) ? p.boxMax.z : 0.f};
    Vec2f px;
    if (!projectToScreen(p.camera, corner, px) || !std::isfinite(px.x) || !std::isfinite(px.y)) return all;
    loX = std::min(loX, px.x);
    loY = std::min(loY, px.y);
    hiX = std::max(hiX, px.x);
    hiY = std::max(hiY, px.y);
  }
  // Clamped in float before the conversion, so that far-off corners stay defined.
  const auto edge = [](float v, int size) {
    return static_cast<int>(std::clamp(v, 0.f, static_cast<float>(size)));
  };
  PixelRect r;
  r.x0 = edge(std::floor(loX - kFootprintMarginPx), p.camera.width);
  r.y0 = edge(std::floor(loY - kFootprintMarginPx), p.camera.height);
  r.x1 = edge(std::ceil(hiX + kFootprintMarginPx), p.camera.width);
  r.y1 = edge(std::ceil(hiY + kFootprintMarginPx), p.camera.height);
  return r;
}

template <class Sampler>
TileWork renderTile(const RenderParams& params, const Sampler& sampler, const PixelRect& footprint, int x0, int y0,
                    int x1, int y1, ImageRgba8& out) {
  TileWork work;
  const std::uint8_t background[4] = {toByte(params.background.x), toByte(params.background.y),
                                      toByte(params.background.z), toByte(1.f)};
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      if (!footprint.contains(x, y)) {
        std::memcpy(out.at(x, y), background, sizeof background);
        continue;
      }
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
using TileFunction = TileWork (*)(const RenderParams&, const Sampler&, const PixelRect&, int, int, int, int,
                                  ImageRgba8&);

#if defined(__x86_64__) && defined(__GNUC__)
// The same tile with every call inlined and compiled for x86-64-v3 (AVX2, FMA, SSE4.1 rounding), chosen at run
// time. Functions left out of line stay generic, so a machine without these instructions never runs them.
template <class Sampler>
__attribute__((target("arch=x86-64-v3"), flatten)) TileWork renderTileX86V3(const RenderParams& params,
                                                                             const Sampler& sampler,
                                                                             const PixelRect& footprint, int x0,
                                                                             int y0, int x1, int y1, ImageRgba8& out) {
  return renderTile(params, sampler, footprint, x0, y0, x1, y1, out);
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
  const PixelRect footprint = boxFootprint(params);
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
      const TileWork work = renderTileHere(params, sampler, footprint, x0, y0, x1, y1, out);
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
