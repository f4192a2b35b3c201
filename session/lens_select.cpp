// The pick through the displayed view, and the lens it opens.
#include "session/lens_select.h"

namespace unveil::session {

LensSelection selectLens(const Volume& volume, const BrickRanges* ranges, const RenderView& view, Vec2f px,
                         const LensSettings& choices, TargetRegionCache* regions) {
  const PreparedFrame frame = prepareFrame(volume, ranges, view);
  const PickResult pick = pickAt(volume, frame, px);
  LensSelection selection;
  selection.hit = pick.hit;
  if (!pick.hit) return selection;
  selection.point = pick.point;
  LensSettings lens = choices;
  lens.centerPx = px;
  lens.target = pick.point;
  lens.targetBoundsMm.reset();  // a picked target is as far as its material runs on
  lens.yawDegrees = 0.f;
  lens.pitchDegrees = 0.f;
  lens.path.clear();
  lens.progress = 1.f;
  RenderView opened = view;
  opened.lens = lens;
  selection.lens = resolveLens(volume, opened, regions);
  return selection;
}

}  // namespace unveil::session
