// Automatic standoff and field of view for the lens (the paper's future work, as fixed in docs/lens.md).
#include "render/lens/lens_auto.h"

#include <algorithm>
#include <cmath>
#include <deque>

#include "render/core/transfer_function.h"
#include "render/volume/host_sampler.h"

namespace unveil {

namespace {
float opacityAt(const std::vector<Vec4f>& lut, float normalizedValue) {
  const TransferFunctionView view{lut.data(), static_cast<int>(lut.size())};
  return lookupTransferFunction(view, normalizedValue).w;
}

// The voxel holding a point, or (-1, -1, -1) for a point outside the volume: a far or non-finite point would not
// fit an int (and converting it would be undefined).
Vec3i voxelOf(const Volume& volume, Vec3f mm) {
  const Vec3f s = volume.spacingMm();
  const Vec3i d = volume.dims();
  const float x = std::floor(mm.x / s.x), y = std::floor(mm.y / s.y), z = std::floor(mm.z / s.z);
  if (!(x >= 0.f && y >= 0.f && z >= 0.f && x < static_cast<float>(d.x) && y < static_cast<float>(d.y) &&
        z < static_cast<float>(d.z))) {
    return {-1, -1, -1};
  }
  return {static_cast<int>(x), static_cast<int>(y), static_cast<int>(z)};
}

Vec3f voxelCenterMm(const Volume& volume, Vec3i v) {
  return Vec3f{static_cast<float>(v.x) + 0.5f, static_cast<float>(v.y) + 0.5f, static_cast<float>(v.z) + 0.5f} *
         volume.spacingMm();
}

bool inVolume(const Volume& volume, Vec3i v) {
  const Vec3i d = volume.dims();
  return v.x >= 0 && v.y >= 0 && v.z >= 0 && v.x < d.x && v.y < d.y && v.z < d.z;
}
}  // namespace

bool regionContainsVoxel(const TargetRegion& r, int x, int y, int z) {
  const int lx = x - r.origin.x, ly = y - r.origin.y, lz = z - r.origin.z;
  if (lx < 0 || ly < 0 || lz < 0 || lx >= r.size.x || ly >= r.size.y || lz >= r.size.z) return false;
  return r.inside[(static_cast<std::size_t>(lz) * r.size.y + ly) * r.size.x + lx] != 0;
}

bool TargetRegionCache::Key::operator==(const Key& other) const {
  const auto sameBox = [](const std::optional<BoxMm>& a, const std::optional<BoxMm>& b) {
    if (a.has_value() != b.has_value()) return false;
    return !a || (a->minMm.x == b->minMm.x && a->minMm.y == b->minMm.y && a->minMm.z == b->minMm.z &&
                  a->maxMm.x == b->maxMm.x && a->maxMm.y == b->maxMm.y && a->maxMm.z == b->maxMm.z);
  };
  if (!(seed.x == other.seed.x && seed.y == other.seed.y && seed.z == other.seed.z)) return false;
  if (!sameBox(ownWithin, other.ownWithin) || lut.size() != other.lut.size()) return false;
  for (std::size_t i = 0; i < lut.size(); ++i) {
    const Vec4f& a = lut[i];
    const Vec4f& b = other.lut[i];
    if (!(a.x == b.x && a.y == b.y && a.z == b.z && a.w == b.w)) return false;
  }
  return true;
}

std::shared_ptr<const TargetRegion> TargetRegionCache::find(const Key& key) const {
  std::lock_guard lock(mutex_);
  for (const auto& [k, region] : entries_) {
    if (k == key) return region;
  }
  return nullptr;
}

void TargetRegionCache::keep(Key key, std::shared_ptr<const TargetRegion> region) {
  std::lock_guard lock(mutex_);
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->first == key) {
      entries_.erase(it);
      break;
    }
  }
  entries_.emplace_front(std::move(key), std::move(region));
  while (entries_.size() > kEntries) entries_.pop_back();
}

std::size_t TargetRegionCache::size() const {
  std::lock_guard lock(mutex_);
  return entries_.size();
}

namespace {

// The pick point lies where opacity accumulated to the threshold, often on the surface: the seed is the first
// voxel at or just behind it that belongs to visible material; (-1, -1, -1) when there is none.
Vec3i regionSeed(const Volume& volume, const std::vector<Vec4f>& lut, Vec3f targetMm, Vec3f axis) {
  const float voxelMm = minComponent(volume.spacingMm());
  Vec3i seed{-1, -1, -1};
  for (int i = 0; i <= 6 && seed.x < 0; ++i) {
    const Vec3i v = voxelOf(volume, targetMm + axis * (static_cast<float>(i) * 0.5f * voxelMm));
    if (inVolume(volume, v) && opacityAt(lut, volume.normalizedAt(v.x, v.y, v.z)) > LensAutoLimits::kRegionOpacity) {
      seed = v;
    }
  }
  // A thin object seen askew may leave every voxel on that walk empty while their interpolation is not: then
  // the voxel of the walk's neighbourhoods (nearest the pick first) that holds the most opaque material.
  for (int i = 0; i <= 6 && seed.x < 0; ++i) {
    const Vec3i v = voxelOf(volume, targetMm + axis * (static_cast<float>(i) * 0.5f * voxelMm));
    float best = LensAutoLimits::kRegionOpacity;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const Vec3i n{v.x + dx, v.y + dy, v.z + dz};
          if (!inVolume(volume, n)) continue;
          const float opacity = opacityAt(lut, volume.normalizedAt(n.x, n.y, n.z));
          if (opacity > best) {
            best = opacity;
            seed = n;
          }
        }
  }
  return seed;
}

TargetRegion growFromSeed(const Volume& volume, const std::vector<Vec4f>& lut, Vec3i seed,
                          const std::optional<BoxMm>& ownWithin) {
  TargetRegion region;
  const int h = LensAutoLimits::kRegionHalfExtentVoxels;
  const Vec3i d = volume.dims();
  region.origin = {std::max(seed.x - h, 0), std::max(seed.y - h, 0), std::max(seed.z - h, 0)};
  const Vec3i end{std::min(seed.x + h + 1, d.x), std::min(seed.y + h + 1, d.y), std::min(seed.z + h + 1, d.z)};
  region.size = {end.x - region.origin.x, end.y - region.origin.y, end.z - region.origin.z};
  std::vector<std::uint8_t> grown(static_cast<std::size_t>(region.size.x) * region.size.y * region.size.z, 0);
  auto local = [&](Vec3i v) {
    return (static_cast<std::size_t>(v.z - region.origin.z) * region.size.y + (v.y - region.origin.y)) * region.size.x +
           (v.x - region.origin.x);
  };
  const float seedValue = volume.normalizedAt(seed.x, seed.y, seed.z);
  Vec3i lo = seed, hi = seed;
  std::deque<Vec3i> queue{seed};
  std::vector<Vec3i> members{seed};  // every grown voxel once, so that the sums below need not scan the box
  grown[local(seed)] = 1;
  const Vec3i kSteps[6] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  while (!queue.empty()) {
    const Vec3i v = queue.front();
    queue.pop_front();
    lo = {std::min(lo.x, v.x), std::min(lo.y, v.y), std::min(lo.z, v.z)};
    hi = {std::max(hi.x, v.x), std::max(hi.y, v.y), std::max(hi.z, v.z)};
    for (const Vec3i& step : kSteps) {
      const Vec3i n{v.x + step.x, v.y + step.y, v.z + step.z};
      if (n.x < region.origin.x || n.y < region.origin.y || n.z < region.origin.z || n.x >= end.x || n.y >= end.y ||
          n.z >= end.z) {
        if (inVolume(volume, n)) region.truncated = true;
        continue;
      }
      if (grown[local(n)]) continue;
      const float value = volume.normalizedAt(n.x, n.y, n.z);
      if (std::fabs(value - seedValue) > LensAutoLimits::kRegionValueTolerance) continue;
      if (opacityAt(lut, value) <= LensAutoLimits::kRegionOpacity) continue;
      if (ownWithin && !ownWithin->contains(voxelCenterMm(volume, n))) continue;
      grown[local(n)] = 1;
      queue.push_back(n);
      members.push_back(n);
    }
  }
  region.empty = false;
  const Vec3f s = volume.spacingMm();
  region.boundsMinMm = Vec3f{static_cast<float>(lo.x), static_cast<float>(lo.y), static_cast<float>(lo.z)} * s;
  region.boundsMaxMm =
      Vec3f{static_cast<float>(hi.x + 1), static_cast<float>(hi.y + 1), static_cast<float>(hi.z + 1)} * s;
  // Bounding sphere about the centroid: tighter than the box's for tilted plates. The sums are of multiples of
  // one half, exact in double, so their order does not matter.
  double sum[3] = {0, 0, 0};
  for (const Vec3i& v : members) {
    sum[0] += v.x + 0.5;
    sum[1] += v.y + 0.5;
    sum[2] += v.z + 0.5;
  }
  const double count = static_cast<double>(members.size());
  region.centerMm = Vec3f{static_cast<float>(sum[0] / count), static_cast<float>(sum[1] / count),
                          static_cast<float>(sum[2] / count)} * s;
  const float halfVoxelDiagonal = 0.5f * length(s);
  for (const Vec3i& v : members) {
    region.radiusMm = std::max(region.radiusMm, length(voxelCenterMm(volume, v) - region.centerMm) + halfVoxelDiagonal);
  }
  // Dilate by one voxel: trilinear samples just outside the object still see its material.
  region.inside.assign(grown.size(), 0);
  for (const Vec3i& v : members) {
    const int x = v.x - region.origin.x, y = v.y - region.origin.y, z = v.z - region.origin.z;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int nx = x + dx, ny = y + dy, nz = z + dz;
          if (nx < 0 || ny < 0 || nz < 0 || nx >= region.size.x || ny >= region.size.y || nz >= region.size.z) continue;
          region.inside[(static_cast<std::size_t>(nz) * region.size.y + ny) * region.size.x + nx] = 1;
        }
  }
  return region;
}

}  // namespace

TargetRegion growTargetRegion(const Volume& volume, const std::vector<Vec4f>& lut, Vec3f targetMm, Vec3f axis,
                              const std::optional<BoxMm>& ownWithin, TargetRegionCache* regions) {
  const Vec3i seed = regionSeed(volume, lut, targetMm, axis);
  if (seed.x < 0) return TargetRegion{};
  if (regions == nullptr) return growFromSeed(volume, lut, seed, ownWithin);
  TargetRegionCache::Key key{seed, lut, ownWithin};
  if (const std::shared_ptr<const TargetRegion> kept = regions->find(key)) return *kept;
  auto grown = std::make_shared<const TargetRegion>(growFromSeed(volume, lut, seed, ownWithin));
  regions->keep(std::move(key), grown);
  return *grown;
}

float freeAxisMm(const Volume& volume, const std::vector<Vec4f>& lut, Vec3f targetMm, Vec3f axis, float maxMm,
                 const std::optional<BoxMm>& ownWithin) {
  const Vec3f box = volume.extentMm();
  maxMm = std::min(maxMm, length(box));  // bounds the walk by the box, however far away the target is
  if (!(maxMm > 0.f)) return std::max(maxMm, 0.f);
  const float stepMm = 0.5f * minComponent(volume.spacingMm());
  const float marginMm = LensAutoLimits::kFreeAxisMarginVoxels * minComponent(volume.spacingMm());
  return withHostSampler(volume, [&](const auto& sampler) {
    auto opaque = [&](Vec3f p) {
      if (p.x < 0 || p.y < 0 || p.z < 0 || p.x >= box.x || p.y >= box.y || p.z >= box.z) return false;
      return opacityAt(lut, sampler.sample(p / volume.spacingMm())) > LensAutoLimits::kOccluderOpacity;
    };
    bool ownMatter = true;  // the target's own, up to its front
    // At most a few samples per voxel of the box's edges (a very anisotropic spacing would ask for more): a walk cut
    // there answers what it found free so far. Clamped as a float before the conversion.
    const Vec3i d = volume.dims();
    const float maxSteps = 4.f * (static_cast<float>(d.x) + static_cast<float>(d.y) + static_cast<float>(d.z)) + 4.f;
    const float wanted = std::ceil((maxMm + marginMm) / stepMm);
    const int steps = static_cast<int>(std::min(wanted, maxSteps));
    for (int i = 0; i <= steps; ++i) {
      const float t = static_cast<float>(i) * stepMm;
      const Vec3f p = targetMm - axis * t;
      const bool here = opaque(p);
      if (ownMatter) {
        ownMatter = here && (!ownWithin || ownWithin->contains(p));  // past the box, matter is in front
        continue;
      }
      if (here) return std::clamp(t - marginMm, 0.f, maxMm);
    }
    return wanted <= maxSteps ? maxMm : std::clamp(static_cast<float>(steps) * stepMm - marginMm, 0.f, maxMm);
  });
}

float autoStandoffMm(const Volume& volume, const std::vector<Vec4f>& lut, const TargetRegion& region, Vec3f targetMm,
                     Vec3f axis, float halfFovRadians, float minMm, float maxMm, float fallbackMm,
                     const std::optional<BoxMm>& ownWithin) {
  const Vec3f box = volume.extentMm();
  // No standoff beyond the box's diagonal: that cone would start outside the volume. It also bounds the walk along
  // the cone below by the box (maxConeSteps), however far away the target is.
  maxMm = std::min(maxMm, length(box));
  // The stop point in free space: no farther than the first matter in front of the target's own.
  const float freeMm = freeAxisMm(volume, lut, targetMm, axis, std::max(maxMm, fallbackMm), ownWithin);
  if (freeMm < minMm) return minMm;
  maxMm = std::min(maxMm, freeMm);
  fallbackMm = std::min(fallbackMm, freeMm);
  if (!(maxMm > minMm)) return fallbackMm;
  const float voxelMm = minComponent(volume.spacingMm());
  const float tanHalf =
      std::tan(std::min(halfFovRadians, radiansFromDegrees(LensAutoLimits::kMaxConeHalfAngleDegrees)));
  // Any axis perpendicular to the lens axis spans the rings.
  const Vec3f helper = std::fabs(axis.z) < 0.9f ? Vec3f{0, 0, 1} : Vec3f{1, 0, 0};
  const Vec3f e1 = normalize(cross(axis, helper));
  const Vec3f e2 = cross(axis, e1);
  constexpr int kRings = 3;
  const int maxConeSteps = static_cast<int>(std::ceil(length(box) / voxelMm)) + 1;

  return withHostSampler(volume, [&](const auto& sampler) {
    auto blocked = [&](Vec3f p) {
      if (p.x < 0 || p.y < 0 || p.z < 0 || p.x >= box.x || p.y >= box.y || p.z >= box.z) return false;
      const Vec3f voxel = p / volume.spacingMm();
      if (opacityAt(lut, sampler.sample(voxel)) <= LensAutoLimits::kOccluderOpacity) return false;
      const Vec3i v{static_cast<int>(voxel.x), static_cast<int>(voxel.y), static_cast<int>(voxel.z)};
      return !regionContainsVoxel(region, v.x, v.y, v.z);
    };
    auto coneClear = [&](float standoff) {
      const Vec3f apex = targetMm - axis * standoff;
      // Cut at the target's front: the last voxel and a half before the target belong to its surface.
      const float cut = standoff - 1.5f * voxelMm;
      // t advances by a voxel from half a voxel, below the box's diagonal: at most maxConeSteps steps.
      int steps = 0;
      for (float t = 0.5f * voxelMm; t < cut && steps < maxConeSteps; t += voxelMm, ++steps) {
        const Vec3f c = apex + axis * t;
        if (blocked(c)) return false;
        const float radius = t * tanHalf;
        auto ringClear = [&](float rr) {
          // Clamped as a float: a huge radius must not overflow the conversion.
          const int n = static_cast<int>(std::clamp(std::ceil(2.f * kPi * rr / voxelMm), 6.f, 64.f));
          for (int j = 0; j < n; ++j) {
            const float phi = 2.f * kPi * static_cast<float>(j) / static_cast<float>(n);
            if (blocked(c + e1 * (rr * std::cos(phi)) + e2 * (rr * std::sin(phi)))) return false;
          }
          return true;
        };
        const float innerSpacing = LensAutoLimits::kConeInnerRingSpacingVoxels * voxelMm;
        for (int ring = 1; ring <= LensAutoLimits::kConeInnerRings; ++ring) {
          const float rr = innerSpacing * static_cast<float>(ring);
          if (rr >= radius / kRings) break;  // from here the thirds are as dense
          if (!ringClear(rr)) return false;
        }
        for (int ring = 1; ring <= kRings; ++ring) {
          if (!ringClear(radius * static_cast<float>(ring) / kRings)) return false;
        }
      }
      return true;
    };
    if (!coneClear(minMm)) return fallbackMm;
    if (coneClear(maxMm)) return maxMm;
    // Cones with a farther apex contain the nearer ones, so clearness is monotone: bisect.
    float lo = minMm, hi = maxMm;
    for (int i = 0; i < 14 && hi - lo > 0.25f * voxelMm; ++i) {
      const float mid = 0.5f * (lo + hi);
      (coneClear(mid) ? lo : hi) = mid;
    }
    return lo;
  });
}

float autoFovDegrees(const TargetRegion& region, Vec3f pStop, Vec3f axis, float minDegrees, float fallbackDegrees) {
  if (region.empty || region.truncated) return std::max(fallbackDegrees, minDegrees);
  const Vec3f center = region.centerMm;
  const float radius = region.radiusMm;
  const Vec3f toCenter = center - pStop;
  const float dist = length(toCenter);
  if (dist <= radius) return 180.f;
  const float offAxis = std::acos(std::clamp(dot(normalize(toCenter), axis), -1.f, 1.f));
  const float halfAngle = offAxis + std::asin(std::min(radius / dist, 1.f));
  const float fov = degreesFromRadians(2.f * halfAngle) * LensAutoLimits::kAutoFovMargin;
  return std::clamp(fov, minDegrees, 180.f);
}

}  // namespace unveil
