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

  float sample(Vec3f v) const {
    const float x = v.x - 0.5f, y = v.y - 0.5f, z = v.z - 0.5f;
    const float fx0 = std::floor(x), fy0 = std::floor(y), fz0 = std::floor(z);
    const float tx = x - fx0, ty = y - fy0, tz = z - fz0;
    const int x0 = std::clamp(static_cast<int>(fx0), 0, nx - 1), x1 = std::clamp(static_cast<int>(fx0) + 1, 0, nx - 1);
    const int y0 = std::clamp(static_cast<int>(fy0), 0, ny - 1), y1 = std::clamp(static_cast<int>(fy0) + 1, 0, ny - 1);
    const int z0 = std::clamp(static_cast<int>(fz0), 0, nz - 1), z1 = std::clamp(static_cast<int>(fz0) + 1, 0, nz - 1);
    const std::int64_t sx = 1, sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
    const T* p00 = data + z0 * sz + y0 * sy;
    const T* p01 = data + z0 * sz + y1 * sy;
    const T* p10 = data + z1 * sz + y0 * sy;
    const T* p11 = data + z1 * sz + y1 * sy;
    auto at = [](const T* row, int i) { return static_cast<float>(row[i]); };
    const float c00 = at(p00, x0 * sx) + (at(p00, x1 * sx) - at(p00, x0 * sx)) * tx;
    const float c01 = at(p01, x0 * sx) + (at(p01, x1 * sx) - at(p01, x0 * sx)) * tx;
    const float c10 = at(p10, x0 * sx) + (at(p10, x1 * sx) - at(p10, x0 * sx)) * tx;
    const float c11 = at(p11, x0 * sx) + (at(p11, x1 * sx) - at(p11, x0 * sx)) * tx;
    const float c0 = c00 + (c01 - c00) * ty;
    const float c1 = c10 + (c11 - c10) * ty;
    return (c0 + (c1 - c0) * tz) * scale + offset;
  }

  Vec3f gradient(Vec3f v, Vec3f spacingMm) const { return centralDifferenceGradient(*this, v, spacingMm); }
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
