// Signed-distance shapes of luggage, each rasterised over its own bounding box through BagWriter.
#include "render/demo/bag_painter.h"

namespace unveil {

float hashNoise(int x, int y, int z, std::uint32_t seed) {
  std::uint32_t h = static_cast<std::uint32_t>(x) * 73856093u ^ static_cast<std::uint32_t>(y) * 19349663u ^
                    static_cast<std::uint32_t>(z) * 83492791u ^ seed * 2654435761u;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return static_cast<float>(h & 0xffffffu) / 16777216.f;
}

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

void paintShell(BagWriter& w, Vec3f lo, Vec3f hi, float wallMm, float material) {
  w.paint(lo - Vec3f{3, 3, 3}, hi + Vec3f{3, 3, 3}, [&](Vec3f p) {
    const float outer = boxDistance(p, lo, hi);
    const float shell = std::max(outer, -outer - wallMm);
    return material * w.edge(shell);
  });
}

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

void paintFabric(BagWriter& w, Vec3f lo, Vec3f hi, std::uint32_t seed, float material) {
  w.paint(lo, hi, [&](Vec3f p) {
    if (boxDistance(p, lo, hi) > 0.f) return 0.f;
    const float layers = 0.5f + 0.5f * std::sin((p.z + 12.f * valueNoise(p, 40.f, seed)) * 0.45f);
    const float n = valueNoise(p, 18.f, seed + 7);
    return layers > 0.55f ? material * (0.8f + 0.4f * n) : 0.f;
  });
}

void paintShuriken(BagWriter& w, const ShurikenShape& s, float material) {
  const float outer = s.radiusMm, inner = 0.3f * outer, hole = 0.12f * outer;
  Vec2f poly[8];
  for (int i = 0; i < 8; ++i) {
    const float angle = static_cast<float>(i) * kPi / 4.f;
    const float r = (i % 2 == 0) ? outer : inner;
    poly[i] = {r * std::cos(angle), r * std::sin(angle)};
  }
  const Vec3f ext{outer + 4, outer + 4, outer + 4};
  w.paint(s.center - ext, s.center + ext, [&](Vec3f p) {
    const Vec3f q = p - s.center;
    const Vec2f uv{dot(q, s.right), dot(q, s.up)};
    const float h = std::fabs(dot(q, s.normal)) - 0.5f * s.thicknessMm;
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

}  // namespace unveil
