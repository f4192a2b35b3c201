// Trilinear volume sampling on the CPU with the conventions of a CUDA 3-D texture (unnormalised coordinates,
// texel centres at i + 0.5, clamp to edge), so both backends sample the same function.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "render/core/ray_march.h"
#include "render/core/vec_math.h"
#include "render/volume.h"

namespace unveil {

template <typename T>
struct CpuSampler {
  const T* data = nullptr;
  int nx = 0, ny = 0, nz = 0;
  float scale = 1.f;   // normalised = raw * scale + offset
  float offset = 0.f;

  // The interpolated value at voxel coordinate v, normalised.
  float sample(Vec3f v) const {
    const float x = v.x - 0.5f, y = v.y - 0.5f, z = v.z - 0.5f;
    const int ix = floorToInt(x), iy = floorToInt(y), iz = floorToInt(z);
    const float tx = x - static_cast<float>(ix), ty = y - static_cast<float>(iy), tz = z - static_cast<float>(iz);
    const std::int64_t sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
    if (inside(ix, nx, 0, 1) && inside(iy, ny, 0, 1) && inside(iz, nz, 0, 1)) {
      // Away from the faces all eight neighbours exist: one base pointer and fixed offsets.
      const T* p = data + iz * sz + iy * sy + ix;
      return blend(p, p + sy, p + sz, p + sz + sy, 0, 1, tx, ty, tz) * scale + offset;
    }
    const int x0 = std::clamp(ix, 0, nx - 1), x1 = std::clamp(ix + 1, 0, nx - 1);
    const int y0 = std::clamp(iy, 0, ny - 1), y1 = std::clamp(iy + 1, 0, ny - 1);
    const int z0 = std::clamp(iz, 0, nz - 1), z1 = std::clamp(iz + 1, 0, nz - 1);
    return blend(data + z0 * sz + y0 * sy, data + z0 * sz + y1 * sy, data + z1 * sz + y0 * sy,
                 data + z1 * sz + y1 * sy, x0, x1, tx, ty, tz) *
               scale +
           offset;
  }

  // Central differences of the interpolated field, one voxel each way (centralDifferenceGradient). A shift by
  // a whole voxel keeps the interpolation weights, so away from the faces the six samples share one set of
  // weights and 32 voxels instead of six separate lookups of eight.
  Vec3f gradient(Vec3f v, Vec3f spacingMm) const {
    const float x = v.x - 0.5f, y = v.y - 0.5f, z = v.z - 0.5f;
    const int ix = floorToInt(x), iy = floorToInt(y), iz = floorToInt(z);
    if (!(inside(ix, nx, 1, 2) && inside(iy, ny, 1, 2) && inside(iz, nz, 1, 2))) {
      return centralDifferenceGradient(*this, v, spacingMm);
    }
    const float tx = x - static_cast<float>(ix), ty = y - static_cast<float>(iy), tz = z - static_cast<float>(iz);
    const std::int64_t sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
    const T* p = data + iz * sz + iy * sy + ix;  // voxel (ix, iy, iz)
    const float gx = blend(p, p + sy, p + sz, p + sz + sy, 1, 2, tx, ty, tz) -
                     blend(p, p + sy, p + sz, p + sz + sy, -1, 0, tx, ty, tz);
    const float gy = blend(p + sy, p + 2 * sy, p + sz + sy, p + sz + 2 * sy, 0, 1, tx, ty, tz) -
                     blend(p - sy, p, p + sz - sy, p + sz, 0, 1, tx, ty, tz);
    const float gz = blend(p + sz, p + sz + sy, p + 2 * sz, p + 2 * sz + sy, 0, 1, tx, ty, tz) -
                     blend(p - sz, p - sz + sy, p, p + sy, 0, 1, tx, ty, tz);
    return Vec3f{gx * scale / spacingMm.x, gy * scale / spacingMm.y, gz * scale / spacingMm.z};
  }

 private:
  // i - lo .. i + hi are all valid indices below n.
  static bool inside(int i, int n, int lo, int hi) {
    return static_cast<unsigned>(i - lo) < static_cast<unsigned>(n - lo - hi);
  }

  // Trilinear blend of the rows p00 (y0, z0), p01 (y1, z0), p10 (y0, z1), p11 (y1, z1) at columns x0, x1.
  static float blend(const T* p00, const T* p01, const T* p10, const T* p11, std::int64_t x0, std::int64_t x1,
                     float tx, float ty, float tz) {
    auto at = [](const T* row, std::int64_t i) { return static_cast<float>(row[i]); };
    const float c00 = at(p00, x0) + (at(p00, x1) - at(p00, x0)) * tx;
    const float c01 = at(p01, x0) + (at(p01, x1) - at(p01, x0)) * tx;
    const float c10 = at(p10, x0) + (at(p10, x1) - at(p10, x0)) * tx;
    const float c11 = at(p11, x0) + (at(p11, x1) - at(p11, x0)) * tx;
    const float c0 = c00 + (c01 - c00) * ty;
    const float c1 = c10 + (c11 - c10) * ty;
    return c0 + (c1 - c0) * tz;
  }
};

template <typename T>
CpuSampler<T> makeCpuSampler(const Volume& volume) {
  CpuSampler<T> s;
  s.data = volume.voxels<T>();
  s.nx = volume.dims().x;
  s.ny = volume.dims().y;
  s.nz = volume.dims().z;
  s.scale = 1.f / (volume.valueMax() - volume.valueMin());
  s.offset = -volume.valueMin() * s.scale;
  return s;
}

// Calls fn(sampler) with the sampler matching the volume's voxel type.
template <typename Fn>
decltype(auto) withCpuSampler(const Volume& volume, Fn&& fn) {
  switch (volume.type()) {
    case VoxelType::kUint8: return fn(makeCpuSampler<std::uint8_t>(volume));
    case VoxelType::kUint16: return fn(makeCpuSampler<std::uint16_t>(volume));
    case VoxelType::kFloat32: break;
  }
  return fn(makeCpuSampler<float>(volume));
}

}  // namespace unveil
