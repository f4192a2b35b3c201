// Helpers for the threat image projection tests: small synthetic bags in the packer's scale.
#pragma once

#include <cstdint>
#include <functional>

#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "render/pack/pack_spec.h"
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

// A suitcase in the packer's scale with clothes and a ceramic screen, converted to `type`: uint8 and float keep
// the same layout on their own scales (layeredBagCalibration gives each scale's materials). The GPU compositing
// test's bag: at these defaults 420 mm a side, room for every threat of the library (the bottle is 301 mm long).
constexpr int kLayeredBagVoxels = 120;
constexpr float kLayeredBagSpacingMm = 3.5f;
inline Volume layeredBagInType(VoxelType type, int size, float spacingMm) {
  Volume packed(VoxelType::kUint16, {size, size, size}, {spacingMm, spacingMm, spacingMm});
  packed.provenance.format = "pack";
  BagWriter w(packed);
  const float e = static_cast<float>(size) * spacingMm;
  paintShell(w, {2, 2, 2}, {e - 2, e - 2, e - 2}, 3.f, DemoMaterials::kPlastic);
  paintFabric(w, {5, 5, 5}, {e - 5, e - 5, 0.3f * e}, 3, DemoMaterials::kFabric);
  paintBox(w, {5, 0.35f * e, 0.3f * e}, {e - 5, 0.35f * e + 12, 0.8f * e}, DemoMaterials::kCeramic);
  if (type == VoxelType::kUint16) return packed;
  Volume out(type, packed.dims(), packed.spacingMm());
  out.provenance.format = "raw";
  const auto* src = packed.voxels<std::uint16_t>();
  for (std::uint64_t i = 0; i < packed.voxelCount(); ++i) {
    if (type == VoxelType::kUint8) {
      out.voxels<std::uint8_t>()[i] = static_cast<std::uint8_t>(src[i] / 240);
    } else {
      out.voxels<float>()[i] = static_cast<float>(src[i]) * 0.05f - 1000.f;  // a Hounsfield-like float scale
    }
  }
  return out;
}

inline MaterialCalibration layeredBagCalibration(VoxelType type) {
  if (type == VoxelType::kUint16) return packScaleCalibration("pack", kBagValueScale, namedMaterials());
  if (type == VoxelType::kUint8) {
    return MaterialCalibration("uint8 test scale", {{Material::kAir, 0}, {Material::kFabric, 45}, {Material::kLiquid, 70},
                                                    {Material::kCeramic, 137}, {Material::kSteel, 230}}, 0, 255);
  }
  return MaterialCalibration("float test scale", {{Material::kAir, -1000}, {Material::kFabric, -460}, {Material::kLiquid, -160},
                                                  {Material::kCeramic, 650}, {Material::kSteel, 1760}}, -1000, 2000);
}

inline std::uint64_t volumeHash(const Volume& v) {
  std::uint64_t h = 1469598103934665603ull;
  for (const std::byte b : v.bytes()) h = (h ^ static_cast<std::uint64_t>(b)) * 1099511628211ull;
  return h;
}

}  // namespace unveil::test
