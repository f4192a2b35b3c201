// A threat on its own, for pictures: rasterised into an empty volume of the packer's scale (so the baggage palette
// colours it as it would appear in a packed bag), with a view that frames it.
#pragma once

#include "render/tip/threat_model.h"
#include "render/view/render_view.h"
#include "render/volume/volume.h"

namespace unveil {

struct ThreatPictureLimits {
  // Voxels along the threat's longest side.
  static constexpr int kDefaultVoxelsAlongLongest = 256;
  static constexpr int kMinVoxelsAlongLongest = 16;
  static constexpr int kMaxVoxelsAlongLongest = 768;
  static constexpr int kMinSizePx = 64;
  static constexpr int kMaxSizePx = 4096;
  // Air around the threat, as a share of its longest side.
  static constexpr float kMarginShare = 0.1f;
};

// The threat at rest in its own frame (long side along x, flat side towards -y), centred in a uint16 volume.
Volume threatPictureVolume(const ThreatModel& threat, int voxelsAlongLongest = ThreatPictureLimits::kDefaultVoxelsAlongLongest);
// A square view from the front, left and above, with the baggage palette and shading.
RenderView threatPictureView(const Volume& volume, const ThreatModel& threat, int sizePx);

}  // namespace unveil
