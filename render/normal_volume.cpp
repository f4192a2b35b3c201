// Unit normals from central differences of the normalised values.
#include "render/normal_volume.h"

#include <algorithm>
#include <cmath>

#include "render/core/vec_math.h"

namespace unveil {

std::vector<PackedNormal> computeUnitNormals(const Volume& volume) {
  const Vec3i d = volume.dims();
  std::vector<PackedNormal> normals(static_cast<std::size_t>(volume.voxelCount()));
  const Vec3f s = volume.spacingMm();
  auto at = [&](int x, int y, int z) {
    return volume.normalizedAt(std::clamp(x, 0, d.x - 1), std::clamp(y, 0, d.y - 1), std::clamp(z, 0, d.z - 1));
  };
  auto quantize = [](float c) { return static_cast<std::int8_t>(std::lrint(std::clamp(c, -1.f, 1.f) * kNormalScale)); };
  for (int z = 0; z < d.z; ++z)
    for (int y = 0; y < d.y; ++y)
      for (int x = 0; x < d.x; ++x) {
        Vec3f g{(at(x + 1, y, z) - at(x - 1, y, z)) / s.x, (at(x, y + 1, z) - at(x, y - 1, z)) / s.y,
                (at(x, y, z + 1) - at(x, y, z - 1)) / s.z};
        const float len = length(g);
        g = len > 1e-6f ? g / len : Vec3f{0, 0, 0};
        normals[volume.index(x, y, z)] = PackedNormal{quantize(g.x), quantize(g.y), quantize(g.z), 0};
      }
  return normals;
}

}  // namespace unveil
