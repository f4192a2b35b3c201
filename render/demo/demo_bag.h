// The built-in demo: a suitcase with clutter, ceramic mugs, metal items, and a ceramic shuriken of the mugs'
// density hidden among them (the paper's baggage scenario). Deterministic for a given size.
#pragma once

#include "render/core/vec_math.h"
#include "render/view/render_view.h"
#include "render/volume/volume.h"

namespace unveil {

// Where the generator put things (world mm), so that tests and the README can aim at them.
struct DemoBagLayout {
  static constexpr float kExtentMm = 600.f;  // the volume is a cube of this edge
  Vec3f shurikenCenter;
  Vec3f shurikenNormal;     // faces the default camera
  Vec3f shurikenRight;      // towards the tip that stays visible from the default view
  Vec3f shurikenUp;
  float shurikenRadiusMm = 50.f;
  Vec3f visibleTip;         // a point on the visible tip
  Vec3f occludingMugCenter; // the mug right in front of the shuriken
  float mugRadiusMm = 40.f;
};

// Normalised material values (the baggage preset is tuned to them).
struct DemoMaterials {
  static constexpr float kFabric = 0.18f;
  static constexpr float kPlastic = 0.33f;
  static constexpr float kPaper = 0.38f;
  static constexpr float kCeramic = 0.55f;
  static constexpr float kGlass = 0.50f;
  static constexpr float kLiquid = 0.28f;
  static constexpr float kBattery = 0.80f;
  static constexpr float kMetal = 0.92f;
};

DemoBagLayout demoBagLayout();
// A cube of `size`^3 uint16 voxels (size in [16, 1024]); value range [0, 60000] maps to normalised [0, 1].
Volume makeDemoBag(int size = 256);
// The default view: the shuriken is mostly hidden behind mugs, one tip visible.
CameraSettings demoBagDefaultCamera();

}  // namespace unveil
