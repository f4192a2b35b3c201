// How much of a projected threat is seen, rendered on the CPU (docs/tip.md, "Measurement"): of the pixels where the
// threat alone shows (inside the lens disk when the view has a lens), those where the picture changes with the
// threat as projected or painted in the bag's densest value (so that a threat of the colour of what lies behind it
// counts as seen).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "render/backend.h"
#include "render/tip/projection.h"
#include "render/view/render_view.h"
#include "render/volume/loaded_volume.h"

namespace unveil::assist_bench {

struct TourShare {
  std::size_t threatPixels = 0, seenPixels = 0, differsPixels = 0;
  // Of the threat's pixels in the whole picture, those inside the disk (does the lens take all of it in).
  std::size_t allThreatPixels = 0;
  float radiusPx = 0.f, standoffMm = 0.f, fovDegrees = 0.f;
  std::string path;  // the lens path's kind, where a session chose one
  int waypoints = 0;
  double renderMs = 0.0;  // the bag's own picture at the view (prepareFrame and render), wall clock
  double seen() const { return threatPixels ? static_cast<double>(seenPixels) / static_cast<double>(threatPixels) : 0.0; }
  double differs() const { return threatPixels ? static_cast<double>(differsPixels) / static_cast<double>(threatPixels) : 0.0; }
  double takenIn() const { return allThreatPixels ? static_cast<double>(threatPixels) / static_cast<double>(allThreatPixels) : 0.0; }
};

// The threat alone, and the bag with the threat in the bag's densest value.
struct ThreatRenders {
  ThreatRenders(const LoadedVolume& without, const Projection& projection, int threads);
  LoadedVolume alone, marked;
};

// The share in `view` (its lens, when it has one, fully resolved: the disk counts). `with` the bag with the threat,
// `without` the same bag without it; the four pictures share the view. `differsPx`, where given, gets the centre
// of every pixel (of those counted) where the picture changes with the threat as projected.
TourShare shareInView(RenderBackend& backend, const LoadedVolume& with, const LoadedVolume& without,
                      const ThreatRenders& threat, const RenderView& view, std::vector<Vec2f>* differsPx = nullptr);

// The share without a lens (the view's lens dropped).
TourShare seenWithoutLens(RenderBackend& backend, const LoadedVolume& with, const LoadedVolume& without,
                          const Projection& projection, const RenderView& view, int threads);

}  // namespace unveil::assist_bench
