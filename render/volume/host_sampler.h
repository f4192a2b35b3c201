// Trilinear sampling of a host volume with the conventions of a CUDA 3-D texture (unnormalised coordinates,
// texel centres at i + 0.5, clamp to edge), so that the CPU backend, picking and the lens's searches on the host
// sample the same function as the GPU.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "render/core/ray_march.h"
#include "render/core/vec_math.h"
#include "render/volume/normal_volume.h"
#include "render/volume/skip_grid.h"
#include "render/volume/volume.h"

namespace unveil {

template <typename T>
struct HostSampler {
  static constexpr bool kLooksUpEverySample = false;  // marchPath: runs of samples between brick lookups
  const T* data = nullptr;
  int nx = 0, ny = 0, nz = 0;
  float scale = 1.f;   // normalised = raw * scale + offset
  float offset = 0.f;
  // computeUnitNormals of the volume, or null: gradients by central differences.
  const PackedNormal* normals = nullptr;

  // The interpolated value at voxel coordinate v, normalised.
  float sample(Vec3f v) const {
    const float x = v.x - 0.5f, y = v.y - 0.5f, z = v.z - 0.5f;
    const int ix = floorToInt(x), iy = floorToInt(y), iz = floorToInt(z);
    const float tx = x - static_cast<float>(ix), ty = y - static_cast<float>(iy), tz = z - static_cast<float>(iz);
    const std::int64_t sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
    if (inside(ix, nx, 0, 1) && inside(iy, ny, 0, 1) && inside(iz, nz, 0, 1)) {
      return interiorValue(iz * sz + iy * sy + ix, tx, ty, tz);
    }
    const int x0 = std::clamp(ix, 0, nx - 1), x1 = std::clamp(ix + 1, 0, nx - 1);
    const int y0 = std::clamp(iy, 0, ny - 1), y1 = std::clamp(iy + 1, 0, ny - 1);
    const int z0 = std::clamp(iz, 0, nz - 1), z1 = std::clamp(iz + 1, 0, nz - 1);
    return blend(data + z0 * sz + y0 * sy, data + z0 * sz + y1 * sy, data + z1 * sz + y0 * sy,
                 data + z1 * sz + y1 * sy, x0, x1, tx, ty, tz) *
               scale +
           offset;
  }

  // Fetches the value at v and returns 0, unless `distances` (clearCellDistances, may be null) shows its cell
  // clear: then it returns that cell's distance d >= 1, reading no voxel; every sample less than d - 1 voxels
  // away in each axis is clear too. Most samples inside occupied bricks are clear space next to an object.
  int sampleOrClearDistance(Vec3f v, const std::uint8_t* distances, float& value) const {
    int ix, iy, iz;
    if (!interiorCell(v, ix, iy, iz)) {
      value = sample(v);
      return 0;
    }
    const std::int64_t i = iz * (static_cast<std::int64_t>(nx) * ny) + static_cast<std::int64_t>(iy) * nx + ix;
    if (distances != nullptr && distances[i] != 0) return distances[i];
    value = interiorValue(i, v.x - 0.5f - static_cast<float>(ix), v.y - 0.5f - static_cast<float>(iy),
                          v.z - 0.5f - static_cast<float>(iz));
    return 0;
  }

  // Central differences of the interpolated field, one voxel each way (centralDifferenceGradient). A shift by
  // a whole voxel keeps the interpolation weights, so away from the faces the six samples share one set of
  // weights and 32 voxels instead of six separate lookups of eight.
  Vec3f gradient(Vec3f v, Vec3f spacingMm) const {
    if (normals != nullptr) return interpolatedNormal(v);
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

  // The precomputed unit normals, trilinearly interpolated like the values (clamped to the edge), as the GPU's
  // normal texture gives them: not unit length between voxels, which shading does not need.
  Vec3f interpolatedNormal(Vec3f v) const {
    const std::int64_t sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
    const float x = v.x - 0.5f, y = v.y - 0.5f, z = v.z - 0.5f;
    int fx, fy, fz;
    if (interiorCell(v, fx, fy, fz)) {
      const PackedNormal* p = normals + fz * sz + fy * sy + fx;
      return blendNormals(p, p + sy, p + sz, p + sz + sy, 0, 1, x - static_cast<float>(fx),
                          y - static_cast<float>(fy), z - static_cast<float>(fz));
    }
    const int ix = floorToInt(x), iy = floorToInt(y), iz = floorToInt(z);
    const std::int64_t x0 = std::clamp(ix, 0, nx - 1), x1 = std::clamp(ix + 1, 0, nx - 1);
    const std::int64_t y0 = std::clamp(iy, 0, ny - 1) * sy, y1 = std::clamp(iy + 1, 0, ny - 1) * sy;
    const std::int64_t z0 = std::clamp(iz, 0, nz - 1) * sz, z1 = std::clamp(iz + 1, 0, nz - 1) * sz;
    return blendNormals(normals + z0 + y0, normals + z0 + y1, normals + z1 + y0, normals + z1 + y1, x0, x1,
                        x - static_cast<float>(ix), y - static_cast<float>(iy), z - static_cast<float>(iz));
  }

 private:
  // The cell of v, floor(v - 0.5) per axis, when all eight of its voxels exist. By truncation of v + 0.5: a floor
  // wherever that is positive, and for the rest a negative index, which is not interior. Rounding of v + 0.5 may
  // move a sample on a cell face into the next cell, which shares that face.
  bool interiorCell(Vec3f v, int& ix, int& iy, int& iz) const {
    ix = static_cast<int>(v.x + 0.5f) - 1;
    iy = static_cast<int>(v.y + 0.5f) - 1;
    iz = static_cast<int>(v.z + 0.5f) - 1;
    return inside(ix, nx, 0, 1) && inside(iy, ny, 0, 1) && inside(iz, nz, 0, 1);
  }

  // The normalised value in the interior cell whose first voxel has index i: one base pointer, fixed offsets.
  float interiorValue(std::int64_t i, float tx, float ty, float tz) const {
    const std::int64_t sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
    const T* p = data + i;
    return blend(p, p + sy, p + sz, p + sz + sy, 0, 1, tx, ty, tz) * scale + offset;
  }

  // Trilinear blend of normals, rows as in blend(), scaled back to unit components.
  static Vec3f blendNormals(const PackedNormal* p00, const PackedNormal* p01, const PackedNormal* p10,
                            const PackedNormal* p11, std::int64_t x0, std::int64_t x1, float tx, float ty, float tz) {
#if defined(__SSE2__)
    const __m128 wx = _mm_set1_ps(tx), wy = _mm_set1_ps(ty), wz = _mm_set1_ps(tz);
    auto lerp4 = [](__m128 a, __m128 b, __m128 t) { return _mm_add_ps(a, _mm_mul_ps(_mm_sub_ps(b, a), t)); };
    // Adjacent columns (the interior) come in one 8-byte read.
    auto row = [&](const PackedNormal* r) {
      __m128 a, b;
      if (x1 == x0 + 1) {
        std::int64_t pair;
        std::memcpy(&pair, r + x0, sizeof pair);
        const __m128i bytes = _mm_cvtsi64_si128(pair);
        const __m128i doubled = _mm_unpacklo_epi8(bytes, bytes);
        a = _mm_cvtepi32_ps(_mm_srai_epi32(_mm_unpacklo_epi16(doubled, doubled), 24));
        b = _mm_cvtepi32_ps(_mm_srai_epi32(_mm_unpackhi_epi16(doubled, doubled), 24));
      } else {
        a = unpack(r + x0);
        b = unpack(r + x1);
      }
      return lerp4(a, b, wx);
    };
    const __m128 c0 = lerp4(row(p00), row(p01), wy);
    const __m128 c1 = lerp4(row(p10), row(p11), wy);
    alignas(16) float n[4];
    _mm_store_ps(n, _mm_mul_ps(lerp4(c0, c1, wz), _mm_set1_ps(1.f / kNormalScale)));
    return Vec3f{n[0], n[1], n[2]};
#else
    auto row = [&](const PackedNormal* r) {
      const PackedNormal a = r[x0], b = r[x1];
      return Vec3f{lerpf(a.x, b.x, tx), lerpf(a.y, b.y, tx), lerpf(a.z, b.z, tx)};
    };
    auto lerp3 = [](Vec3f a, Vec3f b, float t) { return a + (b - a) * t; };
    return lerp3(lerp3(row(p00), row(p01), ty), lerp3(row(p10), row(p11), ty), tz) * (1.f / kNormalScale);
#endif
  }

#if defined(__SSE2__)
  // One packed normal as four floats: the bytes sign-extended to 32 bits.
  static __m128 unpack(const PackedNormal* n) {
    std::int32_t word;
    std::memcpy(&word, n, sizeof word);
    __m128i v = _mm_cvtsi32_si128(word);
    v = _mm_unpacklo_epi8(v, v);
    v = _mm_unpacklo_epi16(v, v);
    return _mm_cvtepi32_ps(_mm_srai_epi32(v, 24));
  }
#endif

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
HostSampler<T> makeHostSampler(const Volume& volume) {
  HostSampler<T> s;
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
decltype(auto) withHostSampler(const Volume& volume, Fn&& fn) {
  switch (volume.type()) {
    case VoxelType::kUint8: return fn(makeHostSampler<std::uint8_t>(volume));
    case VoxelType::kUint16: return fn(makeHostSampler<std::uint16_t>(volume));
    case VoxelType::kFloat32: break;
  }
  return fn(makeHostSampler<float>(volume));
}

}  // namespace unveil
