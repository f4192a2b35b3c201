// Volume sampling on the GPU: hardware trilinear filtering of a 3-D texture, normalised like HostSampler.
#pragma once

#include <cuda_runtime.h>

#include <cstdint>

#include "render/core/ray_march.h"
#include "render/core/vec_math.h"

namespace unveil {

struct CudaTextureSampler {
  static constexpr bool kLooksUpEverySample = true;  // marchPath: a brick lookup per sample keeps warps in step
  cudaTextureObject_t texture = 0;
  float scale = 1.f;   // normalised = fetched * scale + offset (fetched is raw / typeMax for integer textures)
  float offset = 0.f;

  UNVEIL_HD float sample(Vec3f v) const {
#if defined(__CUDA_ARCH__)
    return tex3D<float>(texture, v.x, v.y, v.z) * scale + offset;
#else
    return 0.f * v.x;  // device only; the host never instantiates a CUDA sampler's path
#endif
  }
  // No cell distances on the GPU: every sample is fetched (HostSampler::sampleOrClearDistance).
  UNVEIL_HD int sampleOrClearDistance(Vec3f v, const std::uint8_t*, float& value) const {
    value = sample(v);
    return 0;
  }
  UNVEIL_HD Vec3f gradient(Vec3f v, Vec3f spacingMm) const { return centralDifferenceGradient(*this, v, spacingMm); }
};

// The same volume with gradients read from a precomputed texture of unit normals (signed 8-bit, one fetch
// instead of six); compared with central differences by the benchmark.
// The same sampler reading the CPU's clear-cell distances (clearCellDistances, one byte per voxel in device memory,
// RenderParams' SkipGridView::cellDistance) as HostSampler does: a sample in an interior cell whose distance d is not
// 0 is clear, and so is every sample less than d - 1 voxels on; the march then skips them and fetches nothing.
struct CudaCellDistanceSampler : CudaTextureSampler {
  int nx = 0, ny = 0, nz = 0;  // the volume's voxels a side, for the cell's index
  UNVEIL_HD int sampleOrClearDistance(Vec3f v, const std::uint8_t* distances, float& value) const {
    // HostSampler::interiorCell: the cell of voxels ix..ix + 1 whose trilinear footprint holds v.
    const int ix = static_cast<int>(v.x + 0.5f) - 1, iy = static_cast<int>(v.y + 0.5f) - 1,
              iz = static_cast<int>(v.z + 0.5f) - 1;
    if (distances != nullptr && static_cast<unsigned>(ix) < static_cast<unsigned>(nx - 1) &&
        static_cast<unsigned>(iy) < static_cast<unsigned>(ny - 1) && static_cast<unsigned>(iz) < static_cast<unsigned>(nz - 1)) {
      const std::uint8_t d =
          distances[(static_cast<std::int64_t>(iz) * ny + iy) * static_cast<std::int64_t>(nx) + ix];
      if (d != 0) return d;
    }
    value = sample(v);
    return 0;
  }
};

struct CudaPrecomputedGradientSampler {
  static constexpr bool kLooksUpEverySample = true;
  CudaTextureSampler values;
  cudaTextureObject_t gradients = 0;

  UNVEIL_HD float sample(Vec3f v) const { return values.sample(v); }
  UNVEIL_HD int sampleOrClearDistance(Vec3f v, const std::uint8_t* distances, float& value) const {
    return values.sampleOrClearDistance(v, distances, value);
  }
  UNVEIL_HD Vec3f gradient(Vec3f v, Vec3f) const {
#if defined(__CUDA_ARCH__)
    const float4 g = tex3D<float4>(gradients, v.x, v.y, v.z);
    return Vec3f{g.x, g.y, g.z};
#else
    return v * 0.f;
#endif
  }
};

}  // namespace unveil
