// Helpers for the threat image projection tests: small synthetic bags in the packer's scale.
#pragma once

#include <cstdint>
#include <functional>

#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "render/tip/material_calibration.h"
#include "render/volume/volume.h"

namespace unveil::test {

// A uint16 volume in the packer's scale whose provenance says so (format "pack").
inline Volume packScaleVolume(Vec3i dims, float spacingMm) {
  Volume v(VoxelType::kUint16, dims, Vec3f{spacingMm, spacingMm, spacingMm});
  v.name = "test-bag";
  v.provenance.format = "pack";
  v.setValueRange(0.f, kBagValueScale);
  return v;
}

// A suitcase of 1 mm walls filling the grid but for `marginMm`, with a floor of fabric, and `wall` (if set):
// a ceramic slab standing across the bag between the viewer (towards -y, +z) and its back half.
inline Volume shelfBag(int size, float spacingMm, bool ceramicScreen) {
  Volume v = packScaleVolume({size, size, size}, spacingMm);
  BagWriter w(v);
  const float e = static_cast<float>(size) * spacingMm;
  paintShell(w, {2, 2, 2}, {e - 2, e - 2, e - 2}, 3.f, DemoMaterials::kPlastic);
  paintBox(w, {5, 5, 5}, {e - 5, e - 5, 0.25f * e}, DemoMaterials::kFabric);
  if (ceramicScreen) paintBox(w, {5, 0.35f * e, 0.25f * e}, {e - 5, 0.35f * e + 10, 0.8f * e}, DemoMaterials::kCeramic);
  return v;
}

inline std::uint64_t volumeHash(const Volume& v) {
  std::uint64_t h = 1469598103934665603ull;
  for (const std::byte b : v.bytes()) h = (h ^ static_cast<std::uint64_t>(b)) * 1099511628211ull;
  return h;
}

}  // namespace unveil::test
