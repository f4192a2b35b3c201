// Placement search for threat image projection: candidate orientations and places, dropped onto the contents,
// checked (inside, no overlap, in contact) and scored by how much of the threat hides behind its own density.
#include "render/tip/projection.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <thread>

#include "render/pack/bag_packer.h"

namespace unveil {

namespace {

// Deterministic on every platform, unlike the standard distributions.
class Random {
 public:
  explicit Random(std::uint64_t seed) : state_(seed * 0x9e3779b97f4a7c15ull + 0x7ee1ab5ull) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  float uniform() { return static_cast<float>(next() >> 40) / 16777216.f; }
  float uniform(float lo, float hi) { return lo + (hi - lo) * uniform(); }

 private:
  std::uint64_t state_;
};

// Consecutive samples (half a voxel apart) inside the same-density band that count as an item of that density, not
// the edge of a denser one passing through the band.
constexpr int kSameDensityRunSamples = 2;
// Stride of the scan for same-density voxels that seed candidates behind items, and how many are kept.
constexpr int kSameDensityScanStride = 2;
constexpr std::size_t kMaxSameDensitySeeds = 8192;

class BagReader {
 public:
  explicit BagReader(const Volume& bag) : type_(bag.type()), data_(bag.bytes().data()), dims_(bag.dims()) {}
  float at(std::uint64_t i) const {
    switch (type_) {
      case VoxelType::kUint8: return static_cast<float>(reinterpret_cast<const std::uint8_t*>(data_)[i]);
      case VoxelType::kUint16: return static_cast<float>(reinterpret_cast<const std::uint16_t*>(data_)[i]);
      case VoxelType::kFloat32: return reinterpret_cast<const float*>(data_)[i];
    }
    return 0.f;
  }
  float at(int x, int y, int z) const { return at(index(x, y, z)); }
  std::uint64_t index(int x, int y, int z) const {
    return (static_cast<std::uint64_t>(z) * static_cast<std::uint64_t>(dims_.y) + static_cast<std::uint64_t>(y)) *
               static_cast<std::uint64_t>(dims_.x) +
           static_cast<std::uint64_t>(x);
  }
  bool inGrid(int x, int y, int z) const {
    return x >= 0 && y >= 0 && z >= 0 && x < dims_.x && y < dims_.y && z < dims_.z;
  }
  Vec3i dims() const { return dims_; }

 private:
  VoxelType type_;
  const std::byte* data_;
  Vec3i dims_;
};

// Where a threat may go: a box of voxel indices, and, without a known suitcase, the voxels enclosed by the
// contents along all three axes (between the first and the last occupied voxel of each grid line through them).
class Interior {
 public:
  Interior(const Volume& bag, const MaterialCalibration& calibration, const ProjectionOptions& options) : dims_(bag.dims()) {
    const Vec3f s = bag.spacingMm();
    Vec3f lo, hi;
    bool box = false;
    if (options.interiorMinMm && options.interiorMaxMm) {
      lo = *options.interiorMinMm, hi = *options.interiorMaxMm, box = true;
    } else {
      box = packedSuitcaseInterior(bag, lo, hi);
    }
    if (box) {
      // Voxels whose centres lie inside the box.
      const float l[3] = {lo.x / s.x, lo.y / s.y, lo.z / s.z}, h[3] = {hi.x / s.x, hi.y / s.y, hi.z / s.z};
      const int d[3] = {dims_.x, dims_.y, dims_.z};
      for (int a = 0; a < 3; ++a) {
        lo_[a] = std::max(0, static_cast<int>(std::ceil(l[a] - 0.5f)));
        hi_[a] = std::min(d[a] - 1, static_cast<int>(std::floor(h[a] - 0.5f)));
      }
      return;
    }
    enclosed_ = true;
    const BagReader reader(bag);
    const float occupied = calibration.occupiedThreshold();
    const int dx = dims_.x, dy = dims_.y, dz = dims_.z;
    xFirst_.assign(static_cast<std::size_t>(dy) * dz, dx), xLast_.assign(static_cast<std::size_t>(dy) * dz, -1);
    yFirst_.assign(static_cast<std::size_t>(dx) * dz, dy), yLast_.assign(static_cast<std::size_t>(dx) * dz, -1);
    zFirst_.assign(static_cast<std::size_t>(dx) * dy, dz), zLast_.assign(static_cast<std::size_t>(dx) * dy, -1);
    lo_[0] = dx, lo_[1] = dy, lo_[2] = dz, hi_[0] = hi_[1] = hi_[2] = -1;
    for (int z = 0; z < dz; ++z)
      for (int y = 0; y < dy; ++y)
        for (int x = 0; x < dx; ++x) {
          if (reader.at(x, y, z) < occupied) continue;
          const std::size_t ix = static_cast<std::size_t>(z) * dy + y, iy = static_cast<std::size_t>(z) * dx + x,
                            iz = static_cast<std::size_t>(y) * dx + x;
          xFirst_[ix] = std::min(xFirst_[ix], x), xLast_[ix] = std::max(xLast_[ix], x);
          yFirst_[iy] = std::min(yFirst_[iy], y), yLast_[iy] = std::max(yLast_[iy], y);
          zFirst_[iz] = std::min(zFirst_[iz], z), zLast_[iz] = std::max(zLast_[iz], z);
          lo_[0] = std::min(lo_[0], x), lo_[1] = std::min(lo_[1], y), lo_[2] = std::min(lo_[2], z);
          hi_[0] = std::max(hi_[0], x), hi_[1] = std::max(hi_[1], y), hi_[2] = std::max(hi_[2], z);
        }
  }

  bool contains(int x, int y, int z) const {
    if (x < lo_[0] || y < lo_[1] || z < lo_[2] || x > hi_[0] || y > hi_[1] || z > hi_[2]) return false;
    if (!enclosed_) return true;
    const std::size_t ix = static_cast<std::size_t>(z) * dims_.y + y, iy = static_cast<std::size_t>(z) * dims_.x + x,
                      iz = static_cast<std::size_t>(y) * dims_.x + x;
    return x > xFirst_[ix] && x < xLast_[ix] && y > yFirst_[iy] && y < yLast_[iy] && z > zFirst_[iz] && z < zLast_[iz];
  }
  bool empty() const { return hi_[0] < lo_[0] || hi_[1] < lo_[1] || hi_[2] < lo_[2]; }
  Vec3i lo() const { return {lo_[0], lo_[1], lo_[2]}; }
  Vec3i hi() const { return {hi_[0], hi_[1], hi_[2]}; }

 private:
  Vec3i dims_;
  int lo_[3] = {0, 0, 0}, hi_[3] = {-1, -1, -1};
  bool enclosed_ = false;
  std::vector<int> xFirst_, xLast_, yFirst_, yLast_, zFirst_, zLast_;
};

// One orientation of the threat rasterised once; candidates are whole-voxel translations of it.
struct Orientation {
  ThreatPose pose;
  RasterizedThreat raster;
  std::vector<Vec3i> solid;   // box offsets with coverage >= 1/2
  std::vector<Vec3i> shell;   // their 6-neighbours that are not solid
  std::vector<Vec3i> settle;  // a subset of the solid surface, for the cheap test while dropping
  std::vector<Vec3i> rays;    // a subset of the solid voxels, followed towards the viewer
};

std::vector<Vec3i> strided(const std::vector<Vec3i>& all, int maxCount) {
  if (static_cast<int>(all.size()) <= maxCount) return all;
  std::vector<Vec3i> out;
  const double step = static_cast<double>(all.size()) / maxCount;
  for (int i = 0; i < maxCount; ++i) out.push_back(all[static_cast<std::size_t>(i * step)]);
  return out;
}

Orientation makeOrientation(const ThreatModel& threat, const ThreatPose& pose, Vec3f spacing,
                            const MaterialCalibration& calibration) {
  Orientation o;
  o.pose = pose;
  o.raster = rasterizeThreat(threat, pose, spacing, calibration);
  const Vec3i n = o.raster.sizeVoxels;
  // Solid flags padded by one voxel on each side, so that neighbours of the box's edge voxels are addressable.
  const Vec3i p{n.x + 2, n.y + 2, n.z + 2};
  std::vector<std::uint8_t> solid(static_cast<std::size_t>(p.x) * p.y * p.z, 0);
  auto pad = [&](int x, int y, int z) { return (static_cast<std::size_t>(z + 1) * p.y + (y + 1)) * p.x + (x + 1); };
  for (int z = 0; z < n.z; ++z)
    for (int y = 0; y < n.y; ++y)
      for (int x = 0; x < n.x; ++x) {
        if (o.raster.coverage[o.raster.index(x, y, z)] >= 0.5f) {
          solid[pad(x, y, z)] = 1;
          o.solid.push_back({x, y, z});
        }
      }
  const Vec3i kNeighbours[6] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  std::vector<std::uint8_t> isShell(solid.size(), 0);
  std::vector<Vec3i> surface;
  for (const Vec3i& v : o.solid) {
    bool onSurface = false;
    for (const Vec3i& d : kNeighbours) {
      const int x = v.x + d.x, y = v.y + d.y, z = v.z + d.z;
      if (solid[pad(x, y, z)]) continue;
      onSurface = true;
      if (!isShell[pad(x, y, z)]) {
        isShell[pad(x, y, z)] = 1;
        o.shell.push_back({x, y, z});
      }
    }
    if (onSurface) surface.push_back(v);
  }
  o.settle = strided(surface, ProjectionOptions::kMaxSettleSamples);
  o.rays = strided(o.solid, ProjectionOptions::kMaxScoreRays);
  return o;
}

struct Score {
  bool valid = false;
  float hidden = 0.f, occluded = 0.f, contact = 0.f;
};

class Placer {
 public:
  Placer(const Volume& bag, const MaterialCalibration& calibration, const ThreatModel& threat,
         const ProjectionOptions& options)
      : bag_(bag), reader_(bag), options_(options), interior_(bag, calibration, options),
        primaryValue_(calibration.value(threat.primary)),
        tolerance_(calibration.sameDensityTolerance()), solid_(calibration.solidThreshold()),
        occupied_(calibration.occupiedThreshold()), opaque_(calibration.opaqueThreshold()) {
    // The view direction in voxel units, scaled to steps of half the smallest voxel.
    const Vec3f s = bag.spacingMm();
    const float minSpacing = std::min(s.x, std::min(s.y, s.z));
    const Vec3f v = normalize(options.towardsViewer);
    step_ = Vec3f{v.x / s.x, v.y / s.y, v.z / s.z} * (0.5f * minSpacing);
    stepMm_ = 0.5f * minSpacing;
  }

  const Interior& interior() const { return interior_; }

  // Every sample inside the interior and at most the allowed share of them at or above `threshold` (solid items;
  // or anything at all, for a threat falling through air).
  bool fits(const Orientation& o, const std::vector<Vec3i>& samples, Vec3i t, float threshold) const {
    const Vec3i base{o.raster.originVoxel.x + t.x, o.raster.originVoxel.y + t.y, o.raster.originVoxel.z + t.z};
    const std::size_t allowed = static_cast<std::size_t>(ProjectionOptions::kMaxSolidOverlapShare * static_cast<float>(samples.size()));
    std::size_t overlaps = 0;
    for (const Vec3i& v : samples) {
      const int x = base.x + v.x, y = base.y + v.y, z = base.z + v.z;
      if (!interior_.contains(x, y, z)) return false;
      if (reader_.at(x, y, z) >= threshold && ++overlaps > allowed) return false;
    }
    return true;
  }

  // Lets the candidate fall along -z through air until the next step would touch something: it comes to rest on
  // the contents (clothes included) or on the suitcase's floor. A start among clothes stays there. False when the
  // start overlaps solid items.
  bool settle(const Orientation& o, Vec3i& t) const {
    if (!fits(o, o.settle, t, solid_)) return false;
    for (int steps = 0; steps < bag_.dims().z; ++steps) {
      const Vec3i below{t.x, t.y, t.z - 1};
      if (!fits(o, o.settle, below, occupied_)) break;
      t = below;
    }
    return true;
  }

  bool fitsSolid(const Orientation& o, Vec3i t) const { return fits(o, o.solid, t, solid_); }

  // The checks (inside, no overlap, in contact) decide `valid` when `check` is set; the shares are measured either
  // way (unless a check fails first).
  Score score(const Orientation& o, Vec3i t, bool check = true) const {
    Score s;
    if (o.rays.empty() || (check && !fitsSolid(o, t))) return s;
    const Vec3i base{o.raster.originVoxel.x + t.x, o.raster.originVoxel.y + t.y, o.raster.originVoxel.z + t.z};
    std::size_t touching = 0;
    for (const Vec3i& v : o.shell) {
      const int x = base.x + v.x, y = base.y + v.y, z = base.z + v.z;
      if (reader_.inGrid(x, y, z) && reader_.at(x, y, z) >= occupied_) ++touching;
    }
    s.contact = o.shell.empty() ? 0.f : static_cast<float>(touching) / static_cast<float>(o.shell.size());
    if (check && s.contact < ProjectionOptions::kMinContactShare) return s;
    std::size_t hidden = 0, occluded = 0;
    const Vec3i d = reader_.dims();
    for (const Vec3i& v : o.rays) {
      Vec3f p{static_cast<float>(base.x + v.x) + 0.5f, static_cast<float>(base.y + v.y) + 0.5f,
              static_cast<float>(base.z + v.z) + 0.5f};
      bool same = false, decided = false, opaque = false;
      int run = 0;
      float runStartMm = 0.f, travelledMm = 0.f;
      for (;;) {
        p += step_;
        travelledMm += stepMm_;
        if (p.x < 0.f || p.y < 0.f || p.z < 0.f || p.x >= static_cast<float>(d.x) || p.y >= static_cast<float>(d.y) ||
            p.z >= static_cast<float>(d.z)) {
          break;
        }
        const float value = reader_.at(static_cast<int>(p.x), static_cast<int>(p.y), static_cast<int>(p.z));
        if (std::fabs(value - primaryValue_) <= tolerance_) {
          if (run++ == 0) runStartMm = travelledMm;
          // The first item of its own density on the way to the viewer decides: it hides the voxel when it stands
          // at least the minimum gap in front of it.
          if (run >= kSameDensityRunSamples && !decided) {
            decided = true;
            same = runStartMm >= options_.minOccluderGapMm;
          }
        } else {
          run = 0;
        }
        if (value >= opaque_) opaque = true;
        if (decided && opaque) break;
      }
      hidden += same ? 1 : 0;
      occluded += (same || opaque) ? 1 : 0;
    }
    s.hidden = static_cast<float>(hidden) / static_cast<float>(o.rays.size());
    s.occluded = static_cast<float>(occluded) / static_cast<float>(o.rays.size());
    s.valid = true;
    return s;
  }

  // Same-density voxels inside the interior, as places to hide behind (a bounded, seeded sample of them).
  std::vector<Vec3i> sameDensityVoxels(Random& random) const {
    std::vector<Vec3i> found;
    std::uint64_t seen = 0;
    const Vec3i lo = interior_.lo(), hi = interior_.hi();
    for (int z = lo.z; z <= hi.z; z += kSameDensityScanStride)
      for (int y = lo.y; y <= hi.y; y += kSameDensityScanStride)
        for (int x = lo.x; x <= hi.x; x += kSameDensityScanStride) {
          if (std::fabs(reader_.at(x, y, z) - primaryValue_) > tolerance_ || !interior_.contains(x, y, z)) continue;
          ++seen;
          if (found.size() < kMaxSameDensitySeeds) {
            found.push_back({x, y, z});
          } else {
            const std::uint64_t j = random.next() % seen;
            if (j < kMaxSameDensitySeeds) found[static_cast<std::size_t>(j)] = {x, y, z};
          }
        }
    return found;
  }

  float primaryValue() const { return primaryValue_; }

 private:
  const Volume& bag_;
  BagReader reader_;
  const ProjectionOptions& options_;
  Interior interior_;
  float primaryValue_, tolerance_, solid_, occupied_, opaque_;
  Vec3f step_;
  float stepMm_ = 1.f;
};

Vec3f voxelCenter(Vec3i v, Vec3f spacing) {
  return {(static_cast<float>(v.x) + 0.5f) * spacing.x, (static_cast<float>(v.y) + 0.5f) * spacing.y,
          (static_cast<float>(v.z) + 0.5f) * spacing.z};
}

// The box's solid voxels (coverage >= 1/2) as blocks for scoring marks, their count, and the one nearest their
// centroid (Projection::solidBlocks, anchorMm).
void keepSolidVoxels(Projection& p) {
  const Vec3i n = p.sizeVoxels;
  const Vec3f s = p.bagSpacingMm;
  auto solidAt = [&](int x, int y, int z) {
    return p.coverage[(static_cast<std::size_t>(z) * n.y + y) * n.x + x] >= 128;
  };
  auto centre = [&](int x, int y, int z) {
    return Vec3f{(static_cast<float>(p.originVoxel.x + x) + 0.5f) * s.x, (static_cast<float>(p.originVoxel.y + y) + 0.5f) * s.y,
                 (static_cast<float>(p.originVoxel.z + z) + 0.5f) * s.z};
  };
  double sx = 0, sy = 0, sz = 0;
  p.solidVoxels = 0;
  for (int z = 0; z < n.z; ++z)
    for (int y = 0; y < n.y; ++y)
      for (int x = 0; x < n.x; ++x) {
        if (!solidAt(x, y, z)) continue;
        ++p.solidVoxels;
        const Vec3f c = centre(x, y, z);
        sx += c.x, sy += c.y, sz += c.z;
      }
  p.solidBlocks.clear();
  p.solidBlockVoxels = 1;
  if (p.solidVoxels == 0) {
    p.anchorMm = p.sphereCenterMm;
    return;
  }
  const double count = static_cast<double>(p.solidVoxels);
  const Vec3f centroid{static_cast<float>(sx / count), static_cast<float>(sy / count), static_cast<float>(sz / count)};
  float nearest = std::numeric_limits<float>::max();
  // The smallest block edge that keeps the blocks within the bound (an edge of 1 when the voxels themselves fit).
  int k = 1;
  if (p.solidVoxels > Projection::kMaxSolidBlocks) {
    std::vector<std::uint8_t> occupied;
    // A block holds at most k^3 solid voxels, so no edge below the cube root of their count over the bound does.
    const double least = std::cbrt(static_cast<double>(p.solidVoxels) / static_cast<double>(Projection::kMaxSolidBlocks));
    for (k = std::max(2, static_cast<int>(std::ceil(least)));; ++k) {
      const Vec3i b{(n.x + k - 1) / k, (n.y + k - 1) / k, (n.z + k - 1) / k};
      occupied.assign(static_cast<std::size_t>(b.x) * b.y * b.z, 0);
      std::size_t blocks = 0;
      for (int z = 0; z < n.z; ++z)
        for (int y = 0; y < n.y; ++y)
          for (int x = 0; x < n.x; ++x) {
            if (!solidAt(x, y, z)) continue;
            std::uint8_t& o = occupied[(static_cast<std::size_t>(z / k) * b.y + y / k) * b.x + x / k];
            if (!o) o = 1, ++blocks;
          }
      if (blocks <= Projection::kMaxSolidBlocks) break;
    }
  }
  p.solidBlockVoxels = k;
  const Vec3i b{(n.x + k - 1) / k, (n.y + k - 1) / k, (n.z + k - 1) / k};
  std::vector<std::int32_t> slot(k == 1 ? 0 : static_cast<std::size_t>(b.x) * b.y * b.z, -1);
  p.solidBlocks.reserve(k == 1 ? static_cast<std::size_t>(p.solidVoxels) : 0);
  for (int z = 0; z < n.z; ++z)
    for (int y = 0; y < n.y; ++y)
      for (int x = 0; x < n.x; ++x) {
        if (!solidAt(x, y, z)) continue;
        const Vec3f c = centre(x, y, z);
        const float d = length(c - centroid);
        if (d < nearest) nearest = d, p.anchorMm = c;
        if (k == 1) {
          p.solidBlocks.push_back({c, c});
          continue;
        }
        std::int32_t& at = slot[(static_cast<std::size_t>(z / k) * b.y + y / k) * b.x + x / k];
        if (at < 0) {
          at = static_cast<std::int32_t>(p.solidBlocks.size());
          p.solidBlocks.push_back({c, c});
        } else {
          Projection::SolidBlock& block = p.solidBlocks[static_cast<std::size_t>(at)];
          block.minMm = minVec(block.minMm, c);
          block.maxMm = maxVec(block.maxMm, c);
        }
      }
}

// The raster translated by t, clipped to the grid, as a Projection.
Projection makeProjection(const Volume& bag, const MaterialCalibration& calibration, const ThreatModel& threat,
                          const Orientation& o, Vec3i t, const Score& s, const ProjectionOptions& options) {
  Projection p;
  p.threatName = threat.name;
  p.bagDims = bag.dims();
  p.bagSpacingMm = bag.spacingMm();
  p.bagType = bag.type();
  const Vec3f spacing = bag.spacingMm();
  const Vec3i d = bag.dims();
  const Vec3i first{o.raster.originVoxel.x + t.x, o.raster.originVoxel.y + t.y, o.raster.originVoxel.z + t.z};
  const Vec3i lo{std::max(first.x, 0), std::max(first.y, 0), std::max(first.z, 0)};
  const Vec3i hi{std::min(first.x + o.raster.sizeVoxels.x, d.x), std::min(first.y + o.raster.sizeVoxels.y, d.y),
                 std::min(first.z + o.raster.sizeVoxels.z, d.z)};
  p.originVoxel = lo;
  p.sizeVoxels = {std::max(0, hi.x - lo.x), std::max(0, hi.y - lo.y), std::max(0, hi.z - lo.z)};
  p.values.reserve(p.voxelCount());
  p.coverage.reserve(p.voxelCount());
  for (int z = lo.z; z < hi.z; ++z)
    for (int y = lo.y; y < hi.y; ++y)
      for (int x = lo.x; x < hi.x; ++x) {
        const std::uint64_t i = o.raster.index(x - first.x, y - first.y, z - first.z);
        p.values.push_back(o.raster.values[i]);
        p.coverage.push_back(static_cast<std::uint8_t>(std::lround(clampf(o.raster.coverage[i], 0.f, 1.f) * 255.f)));
      }
  const Vec3f shift{static_cast<float>(t.x) * spacing.x, static_cast<float>(t.y) * spacing.y, static_cast<float>(t.z) * spacing.z};
  p.pose = o.pose;
  p.pose.centerMm = o.pose.centerMm + shift;
  p.sphereCenterMm = o.raster.sphereCenterMm + shift;
  p.sphereRadiusMm = o.raster.sphereRadiusMm;
  for (int corner = 0; corner < 8; ++corner) {
    const Vec3f lo = threat.boundsMinMm, hi = threat.boundsMaxMm;
    p.outlineMm[static_cast<std::size_t>(corner)] =
        p.pose.toWorld({(corner & 1) ? hi.x : lo.x, (corner & 2) ? hi.y : lo.y, (corner & 4) ? hi.z : lo.z});
  }
  keepSolidVoxels(p);
  p.primary = threat.primary;
  p.primaryValue = calibration.value(threat.primary);
  p.calibrationSource = calibration.source();
  p.towardsViewer = normalize(options.towardsViewer);
  p.hiddenShare = s.hidden;
  p.occludedShare = s.occluded;
  p.contactShare = s.contact;
  return p;
}

void checkBag(const Volume& bag) {
  if (bag.voxelCount() == 0) throw TipError("threat image projection needs a non-empty bag volume");
}

}  // namespace

bool packedSuitcaseInterior(const Volume& bag, Vec3f& minMm, Vec3f& maxMm) {
  const std::string* record = bag.provenance.metadataValue(kPackSuitcaseKey);
  if (!record) return false;
  Vec3f lo, hi;
  float wall = 0.f;
  if (std::sscanf(record->c_str(), "[%f, %f, %f] - [%f, %f, %f] mm, wall %f mm", &lo.x, &lo.y, &lo.z, &hi.x, &hi.y,
                  &hi.z, &wall) != 7) {
    return false;
  }
  const Vec3f w{wall, wall, wall};
  minMm = lo + w;
  maxMm = hi - w;
  return maxMm.x > minMm.x && maxMm.y > minMm.y && maxMm.z > minMm.z;
}

Projection projectThreat(const Volume& bag, const MaterialCalibration& calibration, const ThreatModel& threat,
                         std::uint32_t seed, const ProjectionOptions& options) {
  checkBag(bag);
  if (options.orientations < 1 || options.seedsPerOrientation < 1 ||
      options.orientations * options.seedsPerOrientation > ProjectionOptions::kMaxCandidates) {
    throw TipError("projection options: orientations and seeds per orientation must be positive, at most " +
                   std::to_string(ProjectionOptions::kMaxCandidates) + " candidates in all");
  }
  Random random(seed);
  const Placer placer(bag, calibration, threat, options);
  const Interior& interior = placer.interior();
  if (interior.empty()) throw TipError("threat image projection: the bag '" + bag.name + "' has no inside to place a threat in");
  const std::vector<Vec3i> behind = placer.sameDensityVoxels(random);
  const Vec3f spacing = bag.spacingMm();
  const Vec3i ilo = interior.lo(), ihi = interior.hi();
  const Vec3i middle{(ilo.x + ihi.x) / 2, (ilo.y + ihi.y) / 2, (ilo.z + ihi.z) / 2};
  const Vec3f towards = normalize(options.towardsViewer);

  struct Best {
    bool found = false;
    bool visible = false;
    float hidden = -1.f, occluded = 2.f;
    int orientation = -1;
    Vec3i t;
    Score score;
  } best;
  // The orientations are drawn first and rasterised in parallel (the bulk of the work for large threats at fine
  // voxels); the candidates are then tried in a fixed order, so the result does not depend on the thread count.
  std::vector<ThreatPose> poses;
  for (int k = 0; k < options.orientations; ++k) {
    ThreatPose pose = uniformRotation(random.uniform(), random.uniform(), random.uniform());
    pose.centerMm = voxelCenter(middle, spacing);
    poses.push_back(pose);
  }
  std::vector<Orientation> orientations(poses.size());
  {
    const int threads = std::max(1, std::min(options.threads > 0 ? options.threads
                                                                  : static_cast<int>(std::thread::hardware_concurrency()),
                                             options.orientations));
    std::atomic<int> next{0};
    std::vector<std::exception_ptr> errors(static_cast<std::size_t>(threads));
    auto work = [&](int worker) {
      try {
        for (int k = next++; k < options.orientations; k = next++) {
          orientations[static_cast<std::size_t>(k)] = makeOrientation(threat, poses[static_cast<std::size_t>(k)], spacing, calibration);
        }
      } catch (...) {
        errors[static_cast<std::size_t>(worker)] = std::current_exception();
      }
    };
    std::vector<std::thread> workers;
    for (int t = 1; t < threads; ++t) workers.emplace_back(work, t);
    work(0);
    for (auto& w : workers) w.join();
    for (const auto& e : errors) {
      if (e) std::rethrow_exception(e);
    }
  }
  int tried = 0, valid = 0;
  for (int k = 0; k < options.orientations; ++k) {
    const Orientation& o = orientations[static_cast<std::size_t>(k)];
    if (o.solid.empty()) continue;
    for (int s = 0; s < options.seedsPerOrientation; ++s) {
      ++tried;
      Vec3f target;
      if (s % 2 == 0 && !behind.empty()) {
        // Behind an item of the threat's density, as seen from the viewer.
        const Vec3i v = behind[static_cast<std::size_t>(random.next() % behind.size())];
        target = voxelCenter(v, spacing) - towards * (o.raster.sphereRadiusMm * random.uniform(0.6f, 1.6f));
      } else {
        target = Vec3f{random.uniform(static_cast<float>(ilo.x), static_cast<float>(ihi.x) + 1.f) * spacing.x,
                       random.uniform(static_cast<float>(ilo.y), static_cast<float>(ihi.y) + 1.f) * spacing.y,
                       random.uniform(static_cast<float>(ilo.z), static_cast<float>(ihi.z) + 1.f) * spacing.z};
      }
      const Vec3f shift = (target - o.raster.sphereCenterMm) / spacing;
      Vec3i t{static_cast<int>(std::lround(shift.x)), static_cast<int>(std::lround(shift.y)),
              static_cast<int>(std::lround(shift.z))};
      if (!placer.settle(o, t)) continue;
      const Score sc = placer.score(o, t);
      if (!sc.valid) continue;
      ++valid;
      const bool visible = 1.f - sc.occluded >= ProjectionOptions::kMinVisibleShare;
      // A candidate with a visible part beats one without; then more hidden behind its own density wins; without
      // any visible candidate, the least occluded.
      const bool better = !best.found || (visible && !best.visible) ||
                          (visible == best.visible && (visible ? sc.hidden > best.hidden : sc.occluded < best.occluded));
      if (better) {
        best.found = true;
        best.visible = visible;
        best.hidden = sc.hidden;
        best.occluded = sc.occluded;
        best.orientation = k;
        best.t = t;
        best.score = sc;
      }
    }
  }
  if (!best.found) {
    throw TipError("threat image projection found no place for '" + threat.name + "' in '" + bag.name + "' (" +
                   std::to_string(tried) + " candidates tried: none fits inside the suitcase without overlapping "
                   "solid items while touching the contents)");
  }
  Projection p = makeProjection(bag, calibration, threat, orientations[static_cast<std::size_t>(best.orientation)],
                                best.t, best.score, options);
  p.seed = seed;
  p.candidatesTried = tried;
  p.candidatesValid = valid;
  return p;
}

Projection projectThreatAt(const Volume& bag, const MaterialCalibration& calibration, const ThreatModel& threat,
                           const ThreatPose& pose) {
  checkBag(bag);
  ProjectionOptions options;
  const Orientation o = makeOrientation(threat, pose, bag.spacingMm(), calibration);
  // Scored where it is, without the placement's checks deciding anything.
  const Placer placer(bag, calibration, threat, options);
  Score s = placer.score(o, {0, 0, 0}, /*check=*/false);
  s.valid = placer.fitsSolid(o, {0, 0, 0}) && s.contact >= ProjectionOptions::kMinContactShare;
  Projection p = makeProjection(bag, calibration, threat, o, {0, 0, 0}, s, options);
  p.candidatesTried = 1;
  p.candidatesValid = s.valid ? 1 : 0;
  return p;
}

float distanceToThreat(const Projection& projection, Vec3f pointMm) {
  float nearest = std::numeric_limits<float>::infinity();
  for (const Projection::SolidBlock& b : projection.solidBlocks) {
    const Vec3f d = pointMm - minVec(maxVec(pointMm, b.minMm), b.maxMm);
    nearest = std::min(nearest, dot(d, d));
  }
  return std::sqrt(nearest);
}

bool isHit(const Projection& projection, Vec3f markMm) {
  return distanceToThreat(projection, markMm) <= Projection::kHitMarginMm;
}

std::string projectionDigest(const Projection& p) {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&](const void* data, std::size_t bytes) {
    const auto* b = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < bytes; ++i) h = (h ^ b[i]) * 1099511628211ull;
  };
  const std::int32_t box[6] = {p.originVoxel.x, p.originVoxel.y, p.originVoxel.z,
                               p.sizeVoxels.x,  p.sizeVoxels.y,  p.sizeVoxels.z};
  mix(box, sizeof box);
  mix(p.values.data(), p.values.size() * sizeof(float));
  mix(p.coverage.data(), p.coverage.size());
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(h));
  return text;
}

}  // namespace unveil
