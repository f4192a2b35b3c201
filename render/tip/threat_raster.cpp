// Threat rasterisation: each part over its own box, painted over the parts before it by its coverage.
#include "render/tip/threat_raster.h"

#include <algorithm>
#include <cmath>

namespace unveil {

ThreatPose uniformRotation(float u1, float u2, float u3) {
  // A uniformly distributed unit quaternion (K. Shoemake, "Uniform random rotations", Graphics Gems III, 1992).
  const float a = std::sqrt(1.f - u1), b = std::sqrt(u1);
  const float t1 = 2.f * kPi * u2, t2 = 2.f * kPi * u3;
  const float x = a * std::sin(t1), y = a * std::cos(t1), z = b * std::sin(t2), w = b * std::cos(t2);
  ThreatPose pose;
  pose.axisX = {1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)};
  pose.axisY = {2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)};
  pose.axisZ = {2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)};
  return pose;
}

namespace {

// Edge of the blocks of voxels that one distance evaluation may settle at once.
constexpr int kRasterBlock = 4;

// Grid indices whose voxel centres lie in [lo, hi] along one axis.
void indexRange(float lo, float hi, float spacing, int& first, int& last) {
  first = static_cast<int>(std::ceil(lo / spacing - 0.5f));
  last = static_cast<int>(std::floor(hi / spacing - 0.5f));
}

}  // namespace

RasterizedThreat rasterizeThreat(const ThreatModel& model, const ThreatPose& pose, Vec3f spacingMm,
                                 const MaterialCalibration& calibration) {
  const float edgeMm = std::min(spacingMm.x, std::min(spacingMm.y, spacingMm.z));
  const Vec3f margin{edgeMm, edgeMm, edgeMm};
  // The world box of the model's bounds under the pose.
  Vec3f lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
  auto grow = [&](Vec3f a, Vec3f b) {
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3f p = pose.toWorld({(corner & 1) ? b.x : a.x, (corner & 2) ? b.y : a.y, (corner & 4) ? b.z : a.z});
      lo = minVec(lo, p);
      hi = maxVec(hi, p);
    }
  };
  grow(model.boundsMinMm, model.boundsMaxMm);
  lo = lo - margin;
  hi = hi + margin;
  RasterizedThreat out;
  int first[3], last[3];
  indexRange(lo.x, hi.x, spacingMm.x, first[0], last[0]);
  indexRange(lo.y, hi.y, spacingMm.y, first[1], last[1]);
  indexRange(lo.z, hi.z, spacingMm.z, first[2], last[2]);
  out.originVoxel = {first[0], first[1], first[2]};
  out.sizeVoxels = {std::max(0, last[0] - first[0] + 1), std::max(0, last[1] - first[1] + 1),
                    std::max(0, last[2] - first[2] + 1)};
  const std::uint64_t count = static_cast<std::uint64_t>(out.sizeVoxels.x) * static_cast<std::uint64_t>(out.sizeVoxels.y) *
                              static_cast<std::uint64_t>(out.sizeVoxels.z);
  if (count > RasterLimits::kMaxVoxels) {
    throw TipError("threat '" + model.name + "' would take " + std::to_string(count) + " voxels at this spacing, more than " +
                   std::to_string(RasterLimits::kMaxVoxels));
  }
  out.values.assign(count, calibration.value(Material::kAir));
  out.coverage.assign(count, 0.f);

  for (const ThreatPart& p : model.parts) {
    Vec3f a, b;
    shapeBounds(p.shape, a, b);
    Vec3f plo{1e30f, 1e30f, 1e30f}, phi{-1e30f, -1e30f, -1e30f};
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3f q = pose.toWorld({(corner & 1) ? b.x : a.x, (corner & 2) ? b.y : a.y, (corner & 4) ? b.z : a.z});
      plo = minVec(plo, q);
      phi = maxVec(phi, q);
    }
    plo = plo - margin;
    phi = phi + margin;
    int f[3], l[3];
    indexRange(plo.x, phi.x, spacingMm.x, f[0], l[0]);
    indexRange(plo.y, phi.y, spacingMm.y, f[1], l[1]);
    indexRange(plo.z, phi.z, spacingMm.z, f[2], l[2]);
    f[0] = std::max(f[0], first[0]), l[0] = std::min(l[0], last[0]);
    f[1] = std::max(f[1], first[1]), l[1] = std::min(l[1], last[1]);
    f[2] = std::max(f[2], first[2]), l[2] = std::min(l[2], last[2]);
    const bool cut = p.material == Material::kAir;
    const float value = calibration.value(p.material);
    auto apply = [&](int x, int y, int z, float cp) {
      const std::uint64_t i = out.index(x - first[0], y - first[1], z - first[2]);
      float& c = out.coverage[i];
      if (cut) {
        c *= 1.f - cp;
        return;
      }
      // This part over what is there: it takes its share cp, the rest keeps the share it had.
      const float under = c * (1.f - cp);
      const float total = under + cp;
      out.values[i] = (out.values[i] * under + value * cp) / total;
      c = total;
    };
    auto centre = [&](float x, float y, float z) {
      return Vec3f{(x + 0.5f) * spacingMm.x, (y + 0.5f) * spacingMm.y, (z + 0.5f) * spacingMm.z};
    };
    // Blocks of voxels: the shapes' distances change by at most the distance moved, so one evaluation at a block's
    // centre settles the whole block when it lies clear of the surface's smoothed edge (empty or fully covered).
    for (int bz = f[2]; bz <= l[2]; bz += kRasterBlock)
      for (int by = f[1]; by <= l[1]; by += kRasterBlock)
        for (int bx = f[0]; bx <= l[0]; bx += kRasterBlock) {
          const int ex = std::min(bx + kRasterBlock - 1, l[0]), ey = std::min(by + kRasterBlock - 1, l[1]),
                    ez = std::min(bz + kRasterBlock - 1, l[2]);
          const Vec3f mid = centre(0.5f * static_cast<float>(bx + ex), 0.5f * static_cast<float>(by + ey),
                                   0.5f * static_cast<float>(bz + ez));
          const Vec3f half{0.5f * static_cast<float>(ex - bx) * spacingMm.x, 0.5f * static_cast<float>(ey - by) * spacingMm.y,
                           0.5f * static_cast<float>(ez - bz) * spacingMm.z};
          const float reach = length(half);
          const float d = shapeDistance(p.shape, pose.toLocal(mid));
          if (d - reach >= 0.5f * edgeMm) continue;  // every voxel's coverage is 0
          const bool full = d + reach <= -0.5f * edgeMm;  // every voxel's coverage is 1
          for (int z = bz; z <= ez; ++z)
            for (int y = by; y <= ey; ++y)
              for (int x = bx; x <= ex; ++x) {
                if (full) {
                  apply(x, y, z, 1.f);
                  continue;
                }
                const float dv = shapeDistance(p.shape, pose.toLocal(centre(static_cast<float>(x), static_cast<float>(y),
                                                                            static_cast<float>(z))));
                const float cp = clampf(0.5f - dv / edgeMm, 0.f, 1.f);
                if (cp > 0.f) apply(x, y, z, cp);
              }
        }
  }

  // Bounding sphere of every voxel the threat touches: the centre of their box, the farthest voxel corner from it.
  Vec3f slo{1e30f, 1e30f, 1e30f}, shi{-1e30f, -1e30f, -1e30f};
  bool touched = false;
  auto centreOf = [&](int x, int y, int z) {
    return Vec3f{(static_cast<float>(x + first[0]) + 0.5f) * spacingMm.x, (static_cast<float>(y + first[1]) + 0.5f) * spacingMm.y,
                 (static_cast<float>(z + first[2]) + 0.5f) * spacingMm.z};
  };
  for (int z = 0; z < out.sizeVoxels.z; ++z)
    for (int y = 0; y < out.sizeVoxels.y; ++y)
      for (int x = 0; x < out.sizeVoxels.x; ++x) {
        const float c = out.coverage[out.index(x, y, z)];
        if (c >= 0.5f) ++out.solidVoxels;
        if (c <= 0.f) continue;
        touched = true;
        slo = minVec(slo, centreOf(x, y, z));
        shi = maxVec(shi, centreOf(x, y, z));
      }
  if (!touched) {
    out.sphereCenterMm = pose.centerMm;
    return out;
  }
  out.sphereCenterMm = (slo + shi) * 0.5f;
  const Vec3f halfVoxel = spacingMm * 0.5f;
  float r2 = 0.f;
  for (int z = 0; z < out.sizeVoxels.z; ++z)
    for (int y = 0; y < out.sizeVoxels.y; ++y)
      for (int x = 0; x < out.sizeVoxels.x; ++x) {
        if (out.coverage[out.index(x, y, z)] <= 0.f) continue;
        const Vec3f d = centreOf(x, y, z) - out.sphereCenterMm;
        const Vec3f far{std::fabs(d.x) + halfVoxel.x, std::fabs(d.y) + halfVoxel.y, std::fabs(d.z) + halfVoxel.z};
        r2 = std::max(r2, dot(far, far));
      }
  out.sphereRadiusMm = std::sqrt(r2);
  return out;
}

}  // namespace unveil
