// Procedural suitcase generator: each item is rasterised over its own bounding box, denser material wins.
#include "render/demo/demo_bag.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

namespace unveil {

namespace {

constexpr float kValueScale = 60000.f;

Vec3f defaultViewDirection() { return normalize(Vec3f{0.3f, -1.f, 0.55f}); }

// Integer hash noise in [0, 1): deterministic on every platform.
float hashNoise(int x, int y, int z, std::uint32_t seed) {
  std::uint32_t h = static_cast<std::uint32_t>(x) * 73856093u ^ static_cast<std::uint32_t>(y) * 19349663u ^
                    static_cast<std::uint32_t>(z) * 83492791u ^ seed * 2654435761u;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return static_cast<float>(h & 0xffffffu) / 16777216.f;
}

// Smooth value noise on a lattice of `cellMm`.
float valueNoise(Vec3f p, float cellMm, std::uint32_t seed) {
  const Vec3f q = p / cellMm;
  const int x0 = static_cast<int>(std::floor(q.x)), y0 = static_cast<int>(std::floor(q.y)),
            z0 = static_cast<int>(std::floor(q.z));
  const float tx = smoothstepf(0.f, 1.f, q.x - static_cast<float>(x0));
  const float ty = smoothstepf(0.f, 1.f, q.y - static_cast<float>(y0));
  const float tz = smoothstepf(0.f, 1.f, q.z - static_cast<float>(z0));
  float c[2][2][2];
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) c[k][j][i] = hashNoise(x0 + i, y0 + j, z0 + k, seed);
  const float c00 = lerpf(c[0][0][0], c[0][0][1], tx), c01 = lerpf(c[0][1][0], c[0][1][1], tx);
  const float c10 = lerpf(c[1][0][0], c[1][0][1], tx), c11 = lerpf(c[1][1][0], c[1][1][1], tx);
  return lerpf(lerpf(c00, c01, ty), lerpf(c10, c11, ty), tz);
}

class BagWriter {
 public:
  explicit BagWriter(Volume& v) : volume_(v), voxelMm_(v.spacingMm().x) {}

  // Calls density(p) for voxel centres inside [lo, hi] (mm) and keeps the densest material per voxel.
  template <typename DensityFn>
  void paint(Vec3f lo, Vec3f hi, DensityFn density) {
    const Vec3i d = volume_.dims();
    const int x0 = std::max(0, static_cast<int>(std::floor(lo.x / voxelMm_))),
              x1 = std::min(d.x - 1, static_cast<int>(std::ceil(hi.x / voxelMm_)));
    const int y0 = std::max(0, static_cast<int>(std::floor(lo.y / voxelMm_))),
              y1 = std::min(d.y - 1, static_cast<int>(std::ceil(hi.y / voxelMm_)));
    const int z0 = std::max(0, static_cast<int>(std::floor(lo.z / voxelMm_))),
              z1 = std::min(d.z - 1, static_cast<int>(std::ceil(hi.z / voxelMm_)));
    std::uint16_t* data = volume_.voxels<std::uint16_t>();
    for (int z = z0; z <= z1; ++z)
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          const Vec3f p{(static_cast<float>(x) + 0.5f) * voxelMm_, (static_cast<float>(y) + 0.5f) * voxelMm_,
                        (static_cast<float>(z) + 0.5f) * voxelMm_};
          const float v = density(p);
          if (v <= 0.f) continue;
          const auto value = static_cast<std::uint16_t>(std::lround(std::clamp(v, 0.f, 1.f) * kValueScale));
          std::uint16_t& dst = data[volume_.index(x, y, z)];
          dst = std::max(dst, value);
        }
  }

  // Smooth edges over about one voxel keep thin walls from aliasing at low resolutions.
  float edge(float signedDistanceMm) const { return clampf(0.5f - signedDistanceMm / voxelMm_, 0.f, 1.f); }

 private:
  Volume& volume_;
  float voxelMm_;
};

float boxDistance(Vec3f p, Vec3f lo, Vec3f hi) {
  const Vec3f c = (lo + hi) * 0.5f, h = (hi - lo) * 0.5f;
  const Vec3f q{std::fabs(p.x - c.x) - h.x, std::fabs(p.y - c.y) - h.y, std::fabs(p.z - c.z) - h.z};
  const Vec3f outside = maxVec(q, Vec3f{0, 0, 0});
  return length(outside) + std::min(maxComponent(q), 0.f);
}

void paintBox(BagWriter& w, Vec3f lo, Vec3f hi, float material) {
  w.paint(lo - Vec3f{2, 2, 2}, hi + Vec3f{2, 2, 2},
          [&](Vec3f p) { return material * w.edge(boxDistance(p, lo, hi)); });
}

// Upright mug: wall, bottom and a handle (torus) on the +x side.
void paintMug(BagWriter& w, Vec3f base, float radius, float height, float wall, float material) {
  const Vec3f lo = base - Vec3f{radius + 30, radius + 5, 2}, hi = base + Vec3f{radius + 30, radius + 5, height + 2};
  w.paint(lo, hi, [&](Vec3f p) {
    const float dx = p.x - base.x, dy = p.y - base.y, dz = p.z - base.z;
    const float r = std::sqrt(dx * dx + dy * dy);
    const float inHeight = std::max(-dz, dz - height);
    const float wallDist = std::max(std::max(r - radius, (radius - wall) - r), inHeight);
    const float bottomDist = std::max(r - radius, std::max(-dz, dz - wall));
    // Handle: torus in the x-z plane centred beside the wall.
    const float hx = dx - (radius + 4.f), hz = dz - 0.55f * height;
    const float ring = std::sqrt(hx * hx + hz * hz) - 0.3f * height;
    const float handleDist = std::sqrt(ring * ring + dy * dy) - 5.f;
    const float handle = hx > -4.f ? handleDist : 1e9f;
    return material * w.edge(std::min(std::min(wallDist, bottomDist), handle));
  });
}

void paintCylinder(BagWriter& w, Vec3f a, Vec3f b, float radius, float material) {
  const Vec3f lo = minVec(a, b) - Vec3f{radius + 2, radius + 2, radius + 2};
  const Vec3f hi = maxVec(a, b) + Vec3f{radius + 2, radius + 2, radius + 2};
  const Vec3f axis = b - a;
  const float len = length(axis);
  const Vec3f dir = axis / len;
  w.paint(lo, hi, [&](Vec3f p) {
    const float t = dot(p - a, dir);
    const float radial = length(p - a - dir * t);
    const float d = std::max(radial - radius, std::max(-t, t - len));
    return material * w.edge(d);
  });
}

// Four-pointed star plate with a central hole, in the plane spanned by right and up.
void paintShuriken(BagWriter& w, const DemoBagLayout& l, float thickness, float material) {
  const float outer = l.shurikenRadiusMm, inner = 0.3f * outer, hole = 0.12f * outer;
  Vec2f poly[8];
  for (int i = 0; i < 8; ++i) {
    const float angle = static_cast<float>(i) * kPi / 4.f;
    const float r = (i % 2 == 0) ? outer : inner;
    poly[i] = {r * std::cos(angle), r * std::sin(angle)};
  }
  const Vec3f ext{outer + 4, outer + 4, outer + 4};
  w.paint(l.shurikenCenter - ext, l.shurikenCenter + ext, [&](Vec3f p) {
    const Vec3f q = p - l.shurikenCenter;
    const Vec2f uv{dot(q, l.shurikenRight), dot(q, l.shurikenUp)};
    const float h = std::fabs(dot(q, l.shurikenNormal)) - 0.5f * thickness;
    // Signed distance to the star polygon: edge distance, negative inside (even-odd rule).
    float dist = 1e9f;
    bool inside = false;
    for (int i = 0, j = 7; i < 8; j = i++) {
      const Vec2f a = poly[j], b = poly[i];
      const Vec2f ab{b.x - a.x, b.y - a.y}, ap{uv.x - a.x, uv.y - a.y};
      const float t = clampf((ap.x * ab.x + ap.y * ab.y) / (ab.x * ab.x + ab.y * ab.y), 0.f, 1.f);
      dist = std::min(dist, length(Vec2f{ap.x - ab.x * t, ap.y - ab.y * t}));
      if ((a.y > uv.y) != (b.y > uv.y) && uv.x < (b.x - a.x) * (uv.y - a.y) / (b.y - a.y) + a.x) inside = !inside;
    }
    const float planar = std::max(inside ? -dist : dist, hole - length(uv));
    return material * w.edge(std::max(planar, h));
  });
}

}  // namespace

DemoBagLayout demoBagLayout() {
  DemoBagLayout l;
  const Vec3f v = defaultViewDirection();
  l.shurikenCenter = {370.f, 330.f, 255.f};
  l.shurikenNormal = v;
  // Right as seen from the camera (camera right = forward x up with forward = -v).
  l.shurikenRight = normalize(cross(-v, Vec3f{0, 0, 1}));
  l.shurikenUp = cross(l.shurikenRight, -v);
  l.visibleTip = l.shurikenCenter + l.shurikenRight * (0.62f * l.shurikenRadiusMm);
  l.occludingMugCenter = l.shurikenCenter + v * 95.f - l.shurikenRight * 20.f;
  return l;
}

CameraSettings demoBagDefaultCamera() {
  CameraSettings c;
  c.center = {300.f, 300.f, 290.f};
  c.eye = c.center + defaultViewDirection() * 1150.f;
  c.up = {0.f, 0.f, 1.f};
  c.fovYDegrees = 40.f;
  return c;
}

Volume makeDemoBag(int size) {
  if (size < 16 || size > 1024) throw VolumeError("demo bag size must be in [16, 1024], got " + std::to_string(size));
  const float voxelMm = DemoBagLayout::kExtentMm / static_cast<float>(size);
  Volume volume(VoxelType::kUint16, Vec3i{size, size, size}, Vec3f{voxelMm, voxelMm, voxelMm});
  volume.name = "demo-bag";
  volume.provenance = {"demo", "built-in suitcase generator, " + std::to_string(size) + "^3", "uint16"};
  BagWriter w(volume);
  const DemoBagLayout l = demoBagLayout();
  using M = DemoMaterials;

  // Suitcase shell (plastic), 5 mm walls, with a handle and two wheels.
  const Vec3f bagLo{40, 95, 150}, bagHi{560, 505, 420};
  w.paint(bagLo - Vec3f{3, 3, 3}, bagHi + Vec3f{3, 3, 3}, [&](Vec3f p) {
    const float outer = boxDistance(p, bagLo, bagHi);
    const float shell = std::max(outer, -outer - 5.f);
    return M::kPlastic * w.edge(shell);
  });
  paintCylinder(w, {220, 300, 424}, {380, 300, 424}, 9.f, M::kPlastic);
  paintCylinder(w, {70, 110, 145}, {70, 140, 145}, 14.f, M::kPlastic + 0.04f);
  paintCylinder(w, {530, 110, 145}, {530, 140, 145}, 14.f, M::kPlastic + 0.04f);
  paintCylinder(w, {230, 300, 424}, {230, 300, 410}, 5.f, M::kMetal);
  paintCylinder(w, {370, 300, 424}, {370, 300, 410}, 5.f, M::kMetal);

  // Folded clothes: layered fabric in the left half and along the bottom, kept clear of the mugs.
  auto fabric = [&](Vec3f lo, Vec3f hi, std::uint32_t seed) {
    w.paint(lo, hi, [&, lo, hi, seed](Vec3f p) {
      if (boxDistance(p, lo, hi) > 0.f) return 0.f;
      const float layers = 0.5f + 0.5f * std::sin((p.z + 12.f * valueNoise(p, 40.f, seed)) * 0.45f);
      const float n = valueNoise(p, 18.f, seed + 7);
      return layers > 0.55f ? M::kFabric * (0.8f + 0.4f * n) : 0.f;
    });
  };
  fabric({50, 105, 160}, {250, 495, 300}, 1);
  fabric({255, 105, 160}, {550, 230, 205}, 2);
  fabric({440, 380, 160}, {550, 495, 330}, 3);

  // Paper: a book and a magazine.
  paintBox(w, {70, 130, 305}, {230, 250, 335}, M::kPaper);
  paintBox(w, {80, 300, 305}, {220, 480, 312}, M::kPaper - 0.02f);

  // Metal: a wrench, coins, a pair of scissors-like blades, and batteries.
  paintCylinder(w, {100, 290, 350}, {230, 350, 350}, 6.f, M::kMetal);
  paintCylinder(w, {90, 285, 350}, {100, 290, 350}, 14.f, M::kMetal);
  for (int i = 0; i < 5; ++i) {
    const Vec3f c{110.f + 22.f * static_cast<float>(i), 420.f, 352.f + 1.5f * static_cast<float>(i)};
    paintCylinder(w, c, c + Vec3f{0, 0, 2.5f}, 11.f, M::kMetal - 0.03f);
  }
  paintCylinder(w, {470, 150, 230}, {470, 150, 280}, 8.f, M::kBattery);
  paintCylinder(w, {495, 150, 230}, {495, 150, 280}, 8.f, M::kBattery);
  paintBox(w, {300, 420, 215}, {420, 440, 222}, M::kMetal);

  // A glass bottle with liquid.
  paintCylinder(w, {480, 300, 215}, {480, 300, 345}, 32.f, M::kGlass);
  paintCylinder(w, {480, 300, 220}, {480, 300, 335}, 27.f, M::kLiquid);

  // The mugs: two right in front of the shuriken (seen from the default view), more around.
  const Vec3f v = defaultViewDirection();
  const float mugHeight = 95.f;
  const float wall = 6.f;
  auto mugAt = [&](Vec3f center) { paintMug(w, center - Vec3f{0, 0, 0.5f * mugHeight}, l.mugRadiusMm, mugHeight, wall, M::kCeramic); };
  mugAt(l.occludingMugCenter);
  mugAt(l.shurikenCenter + v * 95.f - l.shurikenRight * 102.f);
  mugAt(l.shurikenCenter - v * 40.f - l.shurikenRight * 150.f);
  mugAt(Vec3f{300.f, 420.f, 270.f});

  paintShuriken(w, l, 8.f, M::kCeramic);
  volume.setValueRange(0.f, kValueScale);
  return volume;
}

}  // namespace unveil
