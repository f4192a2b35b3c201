// The lens tour's share of a threat, rendered on the CPU: the tour's lens at the default view and after an orbit.
#include "bench/assist/tour_share.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <utility>

#include "render/core/camera.h"
#include "render/demo/gap_scenes.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/lens/lens_path.h"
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

// Of the pixels where the threat alone shows (inside the disk when given): those seen and those that differ.
void countShares(const ImageRgba8& w, const ImageRgba8& wo, const ImageRgba8& a, const ImageRgba8& m, Vec3f background,
                 std::optional<std::pair<Vec2f, float>> disk, TourShare& share) {
  for (int y = 0; y < w.height; ++y)
    for (int x = 0; x < w.width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(w.width) + static_cast<std::size_t>(x);
      if (!showsSomething(a, i, background)) continue;
      ++share.allThreatPixels;
      if (disk) {
        const float dx = static_cast<float>(x) + 0.5f - disk->first.x, dy = static_cast<float>(y) + 0.5f - disk->first.y;
        if (dx * dx + dy * dy >= disk->second * disk->second) continue;
      }
      ++share.threatPixels;
      const bool differs = channelDifference(w, wo, i) > kDifferentLevels;
      if (differs) ++share.differsPixels;
      if (differs || channelDifference(m, wo, i) > kDifferentLevels) ++share.seenPixels;
    }
}

}  // namespace

TourShares measureTourShares(RenderBackend& backend, const LoadedVolume& with, const LoadedVolume& without,
                             const Projection& projection, const RenderView& defaultView,
                             const std::optional<TourTarget>& target, int threads) {
  TourShares out;
  Volume empty(without.volume.type(), without.volume.dims(), without.volume.spacingMm());
  empty.setValueRange(without.volume.valueMin(), without.volume.valueMax());
  const LoadedVolume alone("alone", compositeThreat(empty, projection, threads));
  // The same threat in the bag's densest value: a threat the colour of what lies behind it still counts as seen.
  Projection marker = projection;
  std::fill(marker.values.begin(), marker.values.end(), calibrationFor(without.volume).ceilingValue());
  const LoadedVolume marked("marked", compositeThreat(without.volume, marker, threads));

  {
    RenderView plain = defaultView;
    plain.lens.reset();
    const ImageRgba8 w = render(backend, with, plain), wo = render(backend, without, plain), a = render(backend, alone, plain),
                     m = render(backend, marked, plain);
    countShares(w, wo, a, m, plain.background, std::nullopt, out.noLens);
  }
  if (!target) return out;
  const Vec3f anchorMm = target->anchorMm;
  const float radiusMm = target->radiusMm;
  LensGap gap;
  try {
    gap = findLensGap(with, defaultView.transferFunction, defaultView.camera.eye, anchorMm);
  } catch (const std::exception& e) {
    out.error = std::string("no gap: ") + e.what();
    return out;
  }
  std::vector<Vec3f> lastFree;
  auto measure = [&](const CameraSettings& camera, TourShare& share) -> bool {
    RenderView view = defaultView;
    view.camera = camera;
    const CameraFrame frame = makeCameraFrame(camera.eye, camera.center, camera.up, camera.fovYDegrees, view.width, view.height);
    Vec2f px;
    if (!projectToScreen(frame, anchorMm, px)) {
      out.error = "the anchor is behind the eye";
      return false;
    }
    px.x = std::clamp(px.x, 0.f, static_cast<float>(view.width));
    px.y = std::clamp(px.y, 0.f, static_cast<float>(view.height));
    Vec2f edge;
    float radiusPx = TourLensSettings::kMinRadiusPx;
    if (projectToScreen(frame, anchorMm + frame.right * radiusMm, edge)) {
      radiusPx = std::max(radiusPx, length(edge - px) * TourLensSettings::kRadiusMargin);
    }
    LensPathRequest request;
    request.eyeMm = camera.eye;
    request.targetMm = anchorMm;
    request.gap = gap;
    request.lastFreePath = lastFree;
    const LensPath path = chooseLensPath(with, view.transferFunction, request);
    if (path.kind != LensPathKind::kNoFreePath) lastFree = path.waypoints;
    LensSettings lens;
    lens.centerPx = px;
    lens.radiusPx = radiusPx;
    lens.target = anchorMm;
    lens.fovDegrees = std::nullopt;
    lens.standoffMm = std::nullopt;
    lens.path = path.waypoints;
    view.lens = lens;
    const ResolvedLens resolved = resolveLens(with.volume, view);
    view.lens = resolved.settings;
    share.radiusPx = resolved.radiusPx;
    share.standoffMm = resolved.settings.standoffMm.value_or(0.f);
    share.fovDegrees = resolved.settings.fovDegrees.value_or(0.f);
    share.path = lensPathKindName(path.kind);
    share.waypoints = static_cast<int>(path.waypoints.size());
    const ImageRgba8 w = render(backend, with, view), wo = render(backend, without, view), a = render(backend, alone, view),
                     m = render(backend, marked, view);
    countShares(w, wo, a, m, view.background, std::make_pair(px, resolved.radiusPx), share);
    return true;
  };
  try {
    if (!measure(defaultView.camera, out.atDefault)) return out;
    measure(orbitAboutCenter(defaultView.camera, TourLensSettings::kOrbitYawDegrees, 0.f), out.afterOrbit);
  } catch (const std::exception& e) {
    out.error = e.what();
  }
  return out;
}

}  // namespace unveil::assist_bench
