// Unit normals from central differences of the normalised values.
#include "render/volume/normal_volume.h"

#include <algorithm>
#include <cmath>

#include "render/core/vec_math.h"

namespace unveil {

namespace {
// Rounds to nearest (halves away from zero) without a library call per component.
std::int8_t quantize(float c) {
  const float scaled = std::clamp(c, -1.f, 1.f) * kNormalScale;
  return static_cast<std::int8_t>(scaled + (scaled >= 0.f ? 0.5f : -0.5f));
}

template <typename T>
void unitNormalsTyped(const Volume& volume, std::vector<PackedNormal>& normals) {
  const T* data = volume.voxels<T>();
  const Vec3i d = volume.dims();
  const Vec3f s = volume.spacingMm();
  // Per axis: the difference of the raw neighbours, in normalised units per millimetre.
  const float range = volume.valueMax() - volume.valueMin();
  const Vec3f perRaw{1.f / (range * s.x), 1.f / (range * s.y), 1.f / (range * s.z)};
  const std::int64_t sy = d.x, sz = static_cast<std::int64_t>(d.x) * d.y;
  for (int z = 0; z < d.z; ++z) {
    const std::int64_t zm = z > 0 ? -sz : 0, zp = z + 1 < d.z ? sz : 0;  // clamped at the faces
    for (int y = 0; y < d.y; ++y) {
      const std::int64_t ym = y > 0 ? -sy : 0, yp = y + 1 < d.y ? sy : 0;
      const std::int64_t row = z * sz + y * sy;
      for (int x = 0; x < d.x; ++x) {
        const std::int64_t i = row + x;
        const std::int64_t xm = x > 0 ? -1 : 0, xp = x + 1 < d.x ? 1 : 0;
        auto at = [&](std::int64_t offset) { return static_cast<float>(data[i + offset]); };
        Vec3f g{(at(xp) - at(xm)) * perRaw.x, (at(yp) - at(ym)) * perRaw.y, (at(zp) - at(zm)) * perRaw.z};
        const float len = length(g);
        g = len > 1e-6f ? g * (1.f / len) : Vec3f{0, 0, 0};
        normals[static_cast<std::size_t>(i)] = PackedNormal{quantize(g.x), quantize(g.y), quantize(g.z), 0};
      }
    }
  }
}
}  // namespace

// The gradient of the normalised values, (raw difference) / (value range * spacing) per axis, as a direction.
std::vector<PackedNormal> computeUnitNormals(const Volume& volume) {
  std::vector<PackedNormal> normals(static_cast<std::size_t>(volume.voxelCount()));
  switch (volume.type()) {
    case VoxelType::kUint8: unitNormalsTyped<std::uint8_t>(volume, normals); break;
    case VoxelType::kUint16: unitNormalsTyped<std::uint16_t>(volume, normals); break;
    case VoxelType::kFloat32: unitNormalsTyped<float>(volume, normals); break;
  }
  return normals;
}

}  // namespace unveil
