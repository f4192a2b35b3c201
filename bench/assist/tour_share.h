// The lens tour's share, measured with the renderer directly: the lens opened on a candidate's anchor as the tour
// opens it (centre at the anchor's projection, radius from the candidate's sphere, standoff, field of view and
// path automatic), and the share of the threat seen inside it (docs/tip.md, "Measurement"), from the default
// view and after an orbit.
#pragma once

#include <optional>
#include <string>

#include "render/backend.h"
#include "render/tip/projection.h"
#include "render/view/render_view.h"
#include "render/volume/loaded_volume.h"

namespace unveil::assist_bench {

struct TourLensSettings {
  // The lens takes in the candidate's sphere as it projects, times this, at least kMinRadiusPx (as the TIP
  // reveal sizes it, web/js/tip_reveal.js), within the renderer's clamp.
  static constexpr float kRadiusMargin = 1.1f;
  static constexpr float kMinRadiusPx = 40.f;
  static constexpr float kOrbitYawDegrees = 20.f;
};

struct TourShare {
  // Of the pixels inside the lens disk where the threat alone shows: those where it is seen (the picture changes
  // with the threat as projected or painted in the densest value) and those where the picture differs.
  std::size_t threatPixels = 0, seenPixels = 0, differsPixels = 0;
  // Of the threat's pixels in the whole lens picture, those inside the disk (does the lens take all of it in).
  std::size_t allThreatPixels = 0;
  float radiusPx = 0.f, standoffMm = 0.f, fovDegrees = 0.f;
  std::string path;  // the automatic path's kind
  int waypoints = 0;
  double seen() const { return threatPixels ? static_cast<double>(seenPixels) / static_cast<double>(threatPixels) : 0.0; }
  double differs() const { return threatPixels ? static_cast<double>(differsPixels) / static_cast<double>(threatPixels) : 0.0; }
  double takenIn() const { return allThreatPixels ? static_cast<double>(threatPixels) / static_cast<double>(allThreatPixels) : 0.0; }
};

struct TourShares {
  // Without the lens, from the default view: of all the threat's pixels, those seen (what the label's hiding
  // means on screen).
  TourShare noLens;
  TourShare atDefault, afterOrbit;
  std::string error;  // non-empty: the lens could not be opened (why)
};

// Where the tour opens the lens: a candidate's anchor and bounding sphere radius.
struct TourTarget {
  Vec3f anchorMm;
  float radiusMm = 0.f;
};

// `with` the bag with its threat, `without` the same bag without it; the threat is `projection`. The share
// without the lens always; the lens's when `target` is given.
TourShares measureTourShares(RenderBackend& backend, const LoadedVolume& with, const LoadedVolume& without,
                             const Projection& projection, const RenderView& defaultView,
                             const std::optional<TourTarget>& target, int threads);

}  // namespace unveil::assist_bench
