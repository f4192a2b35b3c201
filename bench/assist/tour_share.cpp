// The seen share of a projected threat, rendered on the CPU, with or without a lens.
#include "bench/assist/tour_share.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>

#include "render/frame.h"
#include "render/image/image.h"
#include "render/tip/material_calibration.h"
#include "render/tip/tip_composite.h"

namespace unveil::assist_bench {

namespace {

// A pixel whose largest channel difference exceeds this shows something else (as unveil_tip_lens_bench counts).
constexpr int kDifferentLevels = 8;

int channelDifference(const ImageRgba8& a, const ImageRgba8& b, std::size_t pixel) {
  int d = 0;
  for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(a.pixels[4 * pixel + k]) - int(b.pixels[4 * pixel + k])));
  return d;
}

bool showsSomething(const ImageRgba8& alone, std::size_t pixel, Vec3f background) {
  const float bg[3] = {background.x, background.y, background.z};
  int d = 0;
  for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(alone.pixels[4 * pixel + k]) - int(std::lround(bg[k] * 255.f))));
  return d > kDifferentLevels;
}

ImageRgba8 render(RenderBackend& backend, const LoadedVolume& volume, const RenderView& view) {
  const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
  ImageRgba8 image;
  backend.render(volume, frame, image);
  return image;
}

Volume aloneVolume(const Volume& without, const Projection& projection, int threads) {
  Volume empty(without.type(), without.dims(), without.spacingMm());
  empty.setValueRange(without.valueMin(), without.valueMax());
  return compositeThreat(empty, projection, threads);
}

Volume markedVolume(const Volume& without, const Projection& projection, int threads) {
  Projection marker = projection;
  std::fill(marker.values.begin(), marker.values.end(), calibrationFor(without).ceilingValue());
  return compositeThreat(without, marker, threads);
}

}  // namespace

ThreatRenders::ThreatRenders(const LoadedVolume& without, const Projection& projection, int threads)
    : alone("alone", aloneVolume(without.volume, projection, threads)),
      marked("marked", markedVolume(without.volume, projection, threads)) {}

TourShare shareInView(RenderBackend& backend, const LoadedVolume& with, const LoadedVolume& without,
                      const ThreatRenders& threat, const RenderView& view, std::vector<Vec2f>* differsPx) {
  const auto t0 = std::chrono::steady_clock::now();
  const ImageRgba8 w = render(backend, with, view);
  const double renderMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const ImageRgba8 wo = render(backend, without, view), a = render(backend, threat.alone, view),
                   m = render(backend, threat.marked, view);
  TourShare share;
  share.renderMs = renderMs;
  if (view.lens) {
    share.radiusPx = view.lens->radiusPx;
    share.standoffMm = view.lens->standoffMm.value_or(0.f);
    share.fovDegrees = view.lens->fovDegrees.value_or(0.f);
    share.waypoints = static_cast<int>(view.lens->path.size());
  }
  for (int y = 0; y < w.height; ++y)
    for (int x = 0; x < w.width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(w.width) + static_cast<std::size_t>(x);
      if (!showsSomething(a, i, view.background)) continue;
      ++share.allThreatPixels;
      if (view.lens) {
        const float dx = static_cast<float>(x) + 0.5f - view.lens->centerPx.x, dy = static_cast<float>(y) + 0.5f - view.lens->centerPx.y;
        if (dx * dx + dy * dy >= view.lens->radiusPx * view.lens->radiusPx) continue;
      }
      ++share.threatPixels;
      const bool differs = channelDifference(w, wo, i) > kDifferentLevels;
      if (differs) {
        ++share.differsPixels;
        if (differsPx) differsPx->push_back(Vec2f{static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f});
      }
      if (differs || channelDifference(m, wo, i) > kDifferentLevels) ++share.seenPixels;
    }
  return share;
}

TourShare seenWithoutLens(RenderBackend& backend, const LoadedVolume& with, const LoadedVolume& without,
                          const Projection& projection, const RenderView& view, int threads) {
  const ThreatRenders threat(without, projection, threads);
  RenderView plain = view;
  plain.lens.reset();
  return shareInView(backend, with, without, threat, plain);
}

}  // namespace unveil::assist_bench
