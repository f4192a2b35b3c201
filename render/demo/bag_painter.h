// Painting luggage into a uint16 density volume: a writer where the densest material wins per voxel, and the
// shapes the demo bag and packed bags are made of (suitcase shell, fabric, boxes, rods, mugs, the shuriken).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "render/core/vec_math.h"
#include "render/volume/volume.h"

namespace unveil {

// Normalised density 1 is stored as this uint16 value; the baggage preset assumes the range [0, kBagValueScale].
inline constexpr float kBagValueScale = 60000.f;

// Integer hash noise in [0, 1): deterministic on every platform.
float hashNoise(int x, int y, int z, std::uint32_t seed);
// Smooth value noise on a lattice of `cellMm`.
float valueNoise(Vec3f p, float cellMm, std::uint32_t seed);
// Signed distance to an axis-aligned box (negative inside).
float boxDistance(Vec3f p, Vec3f lo, Vec3f hi);

class BagWriter {
 public:
  // `volume` must be uint16. Smooth edges use the smallest voxel edge.
  explicit BagWriter(Volume& volume)
      : volume_(volume), spacing_(volume.spacingMm()),
        edgeMm_(std::min(std::min(spacing_.x, spacing_.y), spacing_.z)) {}

  // Calls density(p) for voxel centres inside [lo, hi] (mm) and keeps the densest material per voxel.
  template <typename DensityFn>
  void paint(Vec3f lo, Vec3f hi, DensityFn density) {
    const Vec3i d = volume_.dims();
    const int x0 = std::max(0, static_cast<int>(std::floor(lo.x / spacing_.x))),
              x1 = std::min(d.x - 1, static_cast<int>(std::ceil(hi.x / spacing_.x)));
    const int y0 = std::max(0, static_cast<int>(std::floor(lo.y / spacing_.y))),
              y1 = std::min(d.y - 1, static_cast<int>(std::ceil(hi.y / spacing_.y)));
    const int z0 = std::max(0, static_cast<int>(std::floor(lo.z / spacing_.z))),
              z1 = std::min(d.z - 1, static_cast<int>(std::ceil(hi.z / spacing_.z)));
    std::uint16_t* data = volume_.voxels<std::uint16_t>();
    for (int z = z0; z <= z1; ++z)
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          const Vec3f p{(static_cast<float>(x) + 0.5f) * spacing_.x, (static_cast<float>(y) + 0.5f) * spacing_.y,
                        (static_cast<float>(z) + 0.5f) * spacing_.z};
          const float v = density(p);
          if (v <= 0.f) continue;
          const auto value = static_cast<std::uint16_t>(std::lround(std::clamp(v, 0.f, 1.f) * kBagValueScale));
          std::uint16_t& dst = data[volume_.index(x, y, z)];
          dst = std::max(dst, value);
        }
  }

  // Smooth edges over about one voxel keep thin walls from aliasing at low resolutions.
  float edge(float signedDistanceMm) const { return clampf(0.5f - signedDistanceMm / edgeMm_, 0.f, 1.f); }

 private:
  Volume& volume_;
  Vec3f spacing_;
  float edgeMm_;
};

// The four-pointed star plate of the threat: in the plane spanned by right and up, facing `normal`.
struct ShurikenShape {
  Vec3f center;
  Vec3f normal;
  Vec3f right;
  Vec3f up;
  float radiusMm = 50.f;
  float thicknessMm = 8.f;
};

void paintBox(BagWriter& w, Vec3f lo, Vec3f hi, float material);
// A hollow box with walls of `wallMm`: the suitcase shell.
void paintShell(BagWriter& w, Vec3f lo, Vec3f hi, float wallMm, float material);
void paintCylinder(BagWriter& w, Vec3f a, Vec3f b, float radius, float material);
// Upright mug standing on `base`: wall, bottom and a handle (torus) on the +x side.
void paintMug(BagWriter& w, Vec3f base, float radius, float height, float wall, float material);
// Folded clothes filling [lo, hi]: noisy horizontal layers of `material`, varied by `seed`.
void paintFabric(BagWriter& w, Vec3f lo, Vec3f hi, std::uint32_t seed, float material);
void paintShuriken(BagWriter& w, const ShurikenShape& shape, float material);

}  // namespace unveil
