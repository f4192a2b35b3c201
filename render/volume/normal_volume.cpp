// Unit normals from central differences of the normalised values.
#include "render/volume/normal_volume.h"

#include <algorithm>
#include <cmath>

#include "render/core/vec_math.h"
#include "render/volume/parallel_ranges.h"
#include "render/volume/table_memory.h"

namespace unveil {

namespace {
// Rounds to nearest (halves away from zero) without a library call per component. min(max()) is std::clamp's
// result (NaN included), in a form the vectoriser takes.
std::int8_t quantize(float c) {
  const float scaled = std::min(std::max(c, -1.f), 1.f) * kNormalScale;
  return static_cast<std::int8_t>(scaled + (scaled >= 0.f ? 0.5f : -0.5f));
}

// The normal from the differences of the raw neighbours (next minus previous) along x, y and z.
inline PackedNormal normalOf(float dx, float dy, float dz, Vec3f perRaw) {
  const Vec3f g{dx * perRaw.x, dy * perRaw.y, dz * perRaw.z};
  const float len = length(g);
  const bool unit = len > 1e-6f;
  const float inv = 1.f / len;
  return PackedNormal{quantize(unit ? g.x * inv : 0.f), quantize(unit ? g.y * inv : 0.f),
                      quantize(unit ? g.z * inv : 0.f), 0};
}

// Voxels per inner loop of constant length inside a row: GCC vectorises such loops at -O2 (render/CMakeLists.txt
// builds this file without errno for sqrt and without float traps, which the vectoriser needs; the values are
// the same).
constexpr int kBlock = 16;

// Each voxel's normal depends only on its neighbours' values: planes are split among threads.
template <typename T>
void unitNormalsTyped(const Volume& volume, std::vector<PackedNormal>& normals, int threads) {
  const T* data = volume.voxels<T>();
  const Vec3i d = volume.dims();
  const Vec3f s = volume.spacingMm();
  // Per axis: the difference of the raw neighbours, in normalised units per millimetre.
  const float range = volume.valueMax() - volume.valueMin();
  const Vec3f perRaw{1.f / (range * s.x), 1.f / (range * s.y), 1.f / (range * s.z)};
  const std::int64_t sy = d.x, sz = static_cast<std::int64_t>(d.x) * d.y;
  const int parts = passThreads(threads, d.z, static_cast<std::int64_t>(volume.voxelCount()), kVoxelsPerPassWorker);
  forEachRange(d.z, parts, [&](int, std::int64_t zBegin, std::int64_t zEnd) {
    for (auto z = static_cast<int>(zBegin); z < zEnd; ++z) {
      const std::int64_t zm = z > 0 ? -sz : 0, zp = z + 1 < d.z ? sz : 0;  // clamped at the faces
      for (int y = 0; y < d.y; ++y) {
        const std::int64_t ym = y > 0 ? -sy : 0, yp = y + 1 < d.y ? sy : 0;
        const std::int64_t row = z * sz + y * sy;
        const T* r = data + row;
        PackedNormal* out = normals.data() + row;
        auto one = [&](int x) {
          const int xm = x > 0 ? -1 : 0, xp = x + 1 < d.x ? 1 : 0;
          out[x] = normalOf(static_cast<float>(r[x + xp]) - static_cast<float>(r[x + xm]),
                            static_cast<float>(r[x + yp]) - static_cast<float>(r[x + ym]),
                            static_cast<float>(r[x + zp]) - static_cast<float>(r[x + zm]), perRaw);
        };
        // Inside the row both x neighbours exist: blocks of kBlock voxels, then the rest one by one.
        int x = 0;
        if (d.x > 0) one(x++);
        for (; x + kBlock < d.x; x += kBlock) {
          for (int k = 0; k < kBlock; ++k) {
            const int i = x + k;
            out[i] = normalOf(static_cast<float>(r[i + 1]) - static_cast<float>(r[i - 1]),
                              static_cast<float>(r[i + yp]) - static_cast<float>(r[i + ym]),
                              static_cast<float>(r[i + zp]) - static_cast<float>(r[i + zm]), perRaw);
          }
        }
        for (; x < d.x; ++x) one(x);
      }
    }
  });
}
}  // namespace

// The gradient of the normalised values, (raw difference) / (value range * spacing) per axis, as a direction.
std::vector<PackedNormal> computeUnitNormals(const Volume& volume, int threads) {
  std::vector<PackedNormal> normals = takeTableMemory<PackedNormal>(static_cast<std::size_t>(volume.voxelCount()));
  switch (volume.type()) {
    case VoxelType::kUint8: unitNormalsTyped<std::uint8_t>(volume, normals, threads); break;
    case VoxelType::kUint16: unitNormalsTyped<std::uint16_t>(volume, normals, threads); break;
    case VoxelType::kFloat32: unitNormalsTyped<float>(volume, normals, threads); break;
  }
  return normals;
}

}  // namespace unveil
