// "Pick, then open a lens there": the double-click of a session, POST /api/v1/pick and `unveil pick` alike.
#pragma once

#include <optional>

#include "render/frame.h"
#include "render/view/render_view.h"
#include "render/volume/skip_grid.h"
#include "render/volume/volume.h"

namespace unveil::session {

struct LensSelection {
  bool hit = false;
  Vec3f point;                      // the picked point, when hit
  std::optional<ResolvedLens> lens;  // the lens that opens there, every automatic value resolved
};

// Casts the ray through px as `view` displays it (bent by its lens, if it has one) and opens a lens on the first
// point where opacity reaches the pick threshold. The new lens keeps the user's choices of `choices` (radius,
// attraction, field of view or "auto", standoff or "auto", falloff, focus transfer function and shading) but not
// the steering that belonged to the previous target (rotation and path). `ranges` may be null (no skipping; the
// pick is the same either way); `regions` (may be null) the volume's cache of grown regions, which keeps the new
// target's for the lens's next resolves. Throws FrameError for a view that cannot be rendered.
LensSelection selectLens(const Volume& volume, const BrickRanges* ranges, const RenderView& view, Vec2f px,
                         const LensSettings& choices, TargetRegionCache* regions = nullptr);

}  // namespace unveil::session
