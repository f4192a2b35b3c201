// The lens path search's grid on the host: the problem's geometry and tables, the CPU's best-first search, and
// the cell path traced back from a cost field. Compiled with -ffp-contract=off (see render/CMakeLists.txt) so
// that classifyPathCell rounds as the device does.
#include "render/lens/lens_path_grid.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <string>

#include "render/core/transfer_function.h"

namespace unveil {

namespace {

bool finite(Vec3f v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

double lengthMm(Vec3f a) { return std::sqrt(double(a.x) * a.x + double(a.y) * a.y + double(a.z) * a.z); }

std::uint8_t levelOfOpacity(float alpha) {
  if (!(alpha > 0.f)) return 0;
  if (alpha >= kPathWallOpacity) return kPathLevelWall;
  const int q = 1 + static_cast<int>(std::floor(alpha / kPathWallOpacity * float(kPathOpacityLevels - 1)));
  return static_cast<std::uint8_t>(std::min(q, kPathOpacityLevels - 1));
}

// The opacity per voxel that level q (1 .. kPathOpacityLevels - 1) stays below.
double levelOpacityBound(int q) { return double(q) / double(kPathOpacityLevels - 1) * kPathWallOpacity; }

// Cells per axis for cell size c over the voxel-coordinate span [lo, hi], and the first window voxel.
struct AxisCells {
  int first = 0;
  int count = 1;
};
AxisCells axisCells(float lo, float hi, int c) {
  AxisCells a;
  a.first = static_cast<int>(std::floor(lo - 0.5f));
  a.count = std::max(1, static_cast<int>(std::ceil((hi - 0.5f - static_cast<float>(a.first)) / static_cast<float>(c))));
  return a;
}

// Min and max of raw voxel values over every cell's window, by separable passes: along x, then y, then z.
template <typename T>
void cellRawRanges(const Volume& volume, const PathGrid& g, std::vector<float>& cellMin, std::vector<float>& cellMax) {
  const T* data = volume.voxels<T>();
  const Vec3i d = volume.dims();
  const int c = g.cellVoxels;
  const int wx = c * g.cells.x + 1, wy = c * g.cells.y + 1, wz = c * g.cells.z + 1;
  auto clampedAxis = [](int first, int count, int n) {
    std::vector<int> v(static_cast<std::size_t>(count));
    for (int k = 0; k < count; ++k) v[static_cast<std::size_t>(k)] = std::clamp(first + k, 0, n - 1);
    return v;
  };
  const std::vector<int> ix = clampedAxis(g.firstVoxel.x, wx, d.x), iy = clampedAxis(g.firstVoxel.y, wy, d.y),
                         iz = clampedAxis(g.firstVoxel.z, wz, d.z);
  const std::size_t cx = static_cast<std::size_t>(g.cells.x), cy = static_cast<std::size_t>(g.cells.y);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  // Along x: cells.x values per voxel row.
  std::vector<float> xMin(cx * wy * wz), xMax(cx * wy * wz);
  for (int z = 0; z < wz; ++z)
    for (int y = 0; y < wy; ++y) {
      const T* row = data + (static_cast<std::int64_t>(iz[static_cast<std::size_t>(z)]) * d.y + iy[static_cast<std::size_t>(y)]) * d.x;
      const std::size_t out = (static_cast<std::size_t>(z) * wy + y) * cx;
      for (std::size_t i = 0; i < cx; ++i) {
        float lo = kInf, hi = -kInf;
        for (int k = 0; k <= c; ++k) {
          const float v = static_cast<float>(row[ix[i * c + k]]);
          if (v != v) {  // NaN: nothing is known of this cell
            lo = -kInf;
            hi = kInf;
          } else {
            lo = std::min(lo, v);
            hi = std::max(hi, v);
          }
        }
        xMin[out + i] = lo;
        xMax[out + i] = hi;
      }
    }
  // Along y.
  std::vector<float> yMin(cx * cy * wz), yMax(cx * cy * wz);
  for (int z = 0; z < wz; ++z)
    for (std::size_t j = 0; j < cy; ++j) {
      const std::size_t out = (static_cast<std::size_t>(z) * cy + j) * cx;
      for (std::size_t i = 0; i < cx; ++i) {
        float lo = kInf, hi = -kInf;
        for (int k = 0; k <= c; ++k) {
          const std::size_t in = (static_cast<std::size_t>(z) * wy + j * c + k) * cx + i;
          lo = std::min(lo, xMin[in]);
          hi = std::max(hi, xMax[in]);
        }
        yMin[out + i] = lo;
        yMax[out + i] = hi;
      }
    }
  // Along z.
  const std::size_t plane = cx * cy;
  cellMin.assign(plane * g.cells.z, 0.f);
  cellMax.assign(plane * g.cells.z, 0.f);
  for (int z = 0; z < g.cells.z; ++z)
    for (std::size_t p = 0; p < plane; ++p) {
      float lo = kInf, hi = -kInf;
      for (int k = 0; k <= c; ++k) {
        const std::size_t in = (static_cast<std::size_t>(z) * c + k) * plane + p;
        lo = std::min(lo, yMin[in]);
        hi = std::max(hi, yMax[in]);
      }
      cellMin[static_cast<std::size_t>(z) * plane + p] = lo;
      cellMax[static_cast<std::size_t>(z) * plane + p] = hi;
    }
}

// A monotone priority queue of 32-bit keys: every key pushed is at least the last one popped, as in a best-first
// search with a consistent estimate. Buckets by the highest bit in which a key differs from the last popped key.
class RadixHeap {
 public:
  bool empty() const { return size_ == 0; }
  void push(std::uint32_t key, std::uint32_t value) {
    buckets_[bucketOf(key)].push_back({key, value});
    ++size_;
  }
  // Call only when not empty.
  std::pair<std::uint32_t, std::uint32_t> pop() {
    if (buckets_[0].empty()) {
      int i = 1;
      while (buckets_[i].empty()) ++i;  // size_ > 0: some bucket holds an entry
      std::uint32_t least = std::numeric_limits<std::uint32_t>::max();
      for (const auto& e : buckets_[i]) least = std::min(least, e.first);
      last_ = least;
      std::vector<std::pair<std::uint32_t, std::uint32_t>> moved;
      moved.swap(buckets_[i]);
      for (const auto& e : moved) buckets_[bucketOf(e.first)].push_back(e);
      moved.clear();
      buckets_[i].swap(moved);  // keep the capacity
    }
    const auto e = buckets_[0].back();
    buckets_[0].pop_back();
    --size_;
    return e;
  }
  std::uint32_t lastKey() const { return last_; }

 private:
  int bucketOf(std::uint32_t key) const { return key == last_ ? 0 : 32 - std::countl_zero(key ^ last_); }
  std::vector<std::pair<std::uint32_t, std::uint32_t>> buckets_[33];
  std::uint32_t last_ = 0;
  std::size_t size_ = 0;
};

}  // namespace

LensPathGridProblem makeLensPathGridProblem(const Volume& volume, const std::vector<Vec4f>& lut,
                                            const TargetRegion& region, Vec3f eyeMm, Vec3f targetMm) {
  if (!finite(eyeMm) || !finite(targetMm)) throw LensPathError("lens path: the eye and the target must be finite");
  if (lut.size() < 2 || lut.size() > (1u << (kPathLevelTableRows - 1))) {
    throw LensPathError("lens path: the transfer function table needs 2 to " +
                        std::to_string(1 << (kPathLevelTableRows - 1)) + " entries");
  }
  using Limits = LensPathGridLimits;
  LensPathGridProblem p;
  const Vec3f spacing = volume.spacingMm();
  const Vec3i dims = volume.dims();
  const Vec3f extent = volume.extentMm();
  p.spacingMm = spacing;
  p.voxelMm = minComponent(spacing);

  // The stretch of the eye's line inside the volume, from where it enters to the target.
  Vec3f entryMm = eyeMm;
  const bool eyeInside = eyeMm.x >= 0.f && eyeMm.y >= 0.f && eyeMm.z >= 0.f && eyeMm.x <= extent.x &&
                         eyeMm.y <= extent.y && eyeMm.z <= extent.z;
  if (!eyeInside) {
    const Vec3f dir = normalize(targetMm - eyeMm);
    const SlabHit hit = intersectBox(eyeMm, dir, Vec3f{0, 0, 0}, extent);
    entryMm = hit.tNear <= hit.tFar && hit.tFar > 0.f ? eyeMm + dir * std::max(hit.tNear, 0.f) : targetMm;
  }
  const float reachVoxels = static_cast<float>(lengthMm(entryMm - targetMm)) / p.voxelMm;
  const float marginMm = std::max(static_cast<float>(Limits::kMinMarginVoxels), Limits::kMarginFraction * reachVoxels) * p.voxelMm;
  const Vec3f loMm = maxVec(minVec(entryMm, targetMm) - Vec3f{marginMm, marginMm, marginMm}, Vec3f{0, 0, 0});
  const Vec3f hiMm = minVec(maxVec(entryMm, targetMm) + Vec3f{marginMm, marginMm, marginMm}, extent);
  Vec3f lo = loMm / spacing, hi = hiMm / spacing;  // voxel coordinates

  int c = 1;
  AxisCells ax, ay, az;
  for (;; c *= 2) {
    ax = axisCells(lo.x, hi.x, c);
    ay = axisCells(lo.y, hi.y, c);
    az = axisCells(lo.z, hi.z, c);
    const std::uint64_t n = std::uint64_t(ax.count) * std::uint64_t(ay.count) * std::uint64_t(az.count);
    if (n <= Limits::kMaxCells || c == Limits::kMaxCellVoxels) break;
  }
  // Too large even at the coarsest cells: keep the block around the target that fits, its front as close to
  // the entry as it allows.
  const std::uint64_t total = std::uint64_t(ax.count) * std::uint64_t(ay.count) * std::uint64_t(az.count);
  if (total > Limits::kMaxCells) {
    const int side = static_cast<int>(std::cbrt(static_cast<double>(Limits::kMaxCells)));
    auto crop = [&](AxisCells& a, float targetV, float entryV) {
      if (a.count <= side) return;
      const float mid = 0.5f * (targetV + entryV);
      const float halfSpan = 0.5f * static_cast<float>(side * c);
      float start = std::clamp(mid - halfSpan, targetV - 2.f * halfSpan + static_cast<float>(c), targetV - static_cast<float>(c));
      start = std::max(start, static_cast<float>(a.first));
      a.first = static_cast<int>(std::floor(start));
      a.count = side;
    };
    const Vec3f targetV = targetMm / spacing, entryV = entryMm / spacing;
    crop(ax, targetV.x, entryV.x);
    crop(ay, targetV.y, entryV.y);
    crop(az, targetV.z, entryV.z);
  }
  p.grid.firstVoxel = {ax.first, ay.first, az.first};
  p.grid.cells = {ax.count, ay.count, az.count};
  p.grid.cellVoxels = c;
  p.grid.volumeDims = dims;

  // Classification tables.
  p.rawScale = 1.f / (volume.valueMax() - volume.valueMin());
  p.rawOffset = -volume.valueMin() * p.rawScale;
  p.lutSize = static_cast<int>(lut.size());
  const std::size_t size = lut.size();
  p.levelTable.assign(kPathLevelTableRows * size, 0);
  for (std::size_t i = 0; i < size; ++i) p.levelTable[i] = levelOfOpacity(lut[i].w);
  for (int k = 1; k < kPathLevelTableRows; ++k) {
    const std::size_t half = std::size_t(1) << (k - 1);
    for (std::size_t i = 0; i < size; ++i) {
      const std::uint8_t a = p.levelTable[(k - 1) * size + i];
      const std::uint8_t b = i + half < size ? p.levelTable[(k - 1) * size + i + half] : a;
      p.levelTable[k * size + i] = std::max(a, b);
    }
  }
  p.levelMultiplier.fill(kPathMultiplierOne);
  p.levelOpticalDepth.fill(0.0);
  for (int q = 1; q < kPathOpacityLevels; ++q) {
    const double depth = -std::log(1.0 - levelOpacityBound(q));
    p.levelOpticalDepth[static_cast<std::size_t>(q)] = depth;
    const double m = kPathMultiplierOne * (1.0 + Limits::kOpacityCostPerDepth * depth);
    p.levelMultiplier[static_cast<std::size_t>(q)] = static_cast<std::uint16_t>(std::min(std::lround(m), 60000l));
  }
  p.levelMultiplier[kPathLevelTarget] = static_cast<std::uint16_t>(std::lround(kPathMultiplierOne * Limits::kTargetCostFactor));
  p.levelMultiplier[kPathLevelWall] = kPathWallMultiplier;
  // Next to a wall a path pays one more length, two cells away half of one, three away an eighth.
  p.clearanceMultiplier = {0, kPathMultiplierOne, kPathMultiplierOne / 2, kPathMultiplierOne / 8};
  for (int m = 0; m < kPathMoves; ++m) {
    const Vec3i o = pathMoveOffset(m);
    const double dx = o.x * double(spacing.x), dy = o.y * double(spacing.y), dz = o.z * double(spacing.z);
    const double units = c * std::sqrt(dx * dx + dy * dy + dz * dz) / p.voxelMm * kPathCostPerVoxel;
    p.moveLength[static_cast<std::size_t>(m)] = static_cast<std::uint32_t>(std::ceil(units - 1e-9));
  }

  // The target's cells: every cell whose window holds a voxel of the (dilated) region.
  const std::uint32_t n = p.cellCount();
  std::vector<std::uint8_t> isTarget(n, 0);
  auto cellRange = [&](int voxel, int first, int count, int& i0, int& i1) {
    // Windows [first + c i, first + c (i + 1)] that contain the voxel.
    const int rel = voxel - first;
    i1 = rel >= 0 ? rel / c : -1;
    i0 = rel - c >= 0 ? (rel - 1) / c : 0;  // ceil((rel - c) / c) for rel >= c
    if (rel < c) i0 = 0;
    i1 = std::min(i1, count - 1);
    return i0 <= i1;
  };
  if (!region.empty) {
    for (int z = 0; z < region.size.z; ++z)
      for (int y = 0; y < region.size.y; ++y)
        for (int x = 0; x < region.size.x; ++x) {
          if (!region.inside[(static_cast<std::size_t>(z) * region.size.y + y) * region.size.x + x]) continue;
          int x0, x1, y0, y1, z0, z1;
          if (!cellRange(x + region.origin.x, p.grid.firstVoxel.x, p.grid.cells.x, x0, x1) ||
              !cellRange(y + region.origin.y, p.grid.firstVoxel.y, p.grid.cells.y, y0, y1) ||
              !cellRange(z + region.origin.z, p.grid.firstVoxel.z, p.grid.cells.z, z0, z1)) {
            continue;
          }
          for (int cz = z0; cz <= z1; ++cz)
            for (int cy = y0; cy <= y1; ++cy)
              for (int cx = x0; cx <= x1; ++cx) isTarget[pathCellIndex(p.grid, cx, cy, cz)] = 1;
        }
  }
  // The goal: the cell of the target point, passable whatever its material.
  const Vec3f targetV = targetMm / spacing;
  auto cellAxis = [&](float v, int first, int count) {
    return std::clamp(static_cast<int>(std::floor((v - 0.5f - static_cast<float>(first)) / static_cast<float>(c))), 0,
                      count - 1);
  };
  p.goalCell = pathCellIndex(p.grid, cellAxis(targetV.x, ax.first, ax.count), cellAxis(targetV.y, ay.first, ay.count),
                             cellAxis(targetV.z, az.first, az.count));
  isTarget[p.goalCell] = 1;
  for (std::uint32_t i = 0; i < n; ++i)
    if (isTarget[i]) p.targetCells.push_back(i);

  // Seeds: cells on the faces of the volume that face the eye (the leg from the eye to them runs outside the
  // volume), or the eye's own cell when it is inside.
  std::vector<std::uint32_t> seedCost(n, kPathUnreached);
  auto addSeed = [&](int x, int y, int z) {
    const std::uint32_t cell = pathCellIndex(p.grid, x, y, z);
    const double units = lengthMm(pathCellCenterMm(p, cell) - eyeMm) / p.voxelMm * kPathCostPerVoxel;
    const double capped = std::min(units, double(kPathUnreached / 4));
    seedCost[cell] = std::min(seedCost[cell], static_cast<std::uint32_t>(std::ceil(capped)));
  };
  if (eyeInside) {
    const Vec3f eyeV = eyeMm / spacing;
    addSeed(cellAxis(eyeV.x, ax.first, ax.count), cellAxis(eyeV.y, ay.first, ay.count),
            cellAxis(eyeV.z, az.first, az.count));
  } else {
    const Vec3f eyeV = eyeMm / spacing;
    const Vec3i cells = p.grid.cells;
    const int firstV[3] = {ax.first, ay.first, az.first};
    const int counts[3] = {ax.count, ay.count, az.count};
    const float eyeA[3] = {eyeV.x, eyeV.y, eyeV.z};
    const int dimA[3] = {dims.x, dims.y, dims.z};
    for (int axis = 0; axis < 3; ++axis) {
      // The first cell's points start at first + 0.5 voxels, the last one's end at first + c * count + 0.5.
      const bool lowFace = eyeA[axis] < 0.f && firstV[axis] <= -1;
      const bool highFace = eyeA[axis] > static_cast<float>(dimA[axis]) &&
                            firstV[axis] + c * counts[axis] + 1 > dimA[axis];
      for (int side = 0; side < 2; ++side) {
        if (side == 0 ? !lowFace : !highFace) continue;
        const int layer = side == 0 ? 0 : counts[axis] - 1;
        for (int b = 0; b < (axis == 2 ? cells.y : cells.z); ++b)
          for (int a = 0; a < (axis == 0 ? cells.y : cells.x); ++a) {
            if (axis == 0) addSeed(layer, a, b);
            if (axis == 1) addSeed(a, layer, b);
            if (axis == 2) addSeed(a, b, layer);
          }
      }
    }
  }
  for (std::uint32_t i = 0; i < n; ++i)
    if (seedCost[i] != kPathUnreached) p.seeds.push_back({i, seedCost[i]});
  return p;
}

Vec3f pathCellCenterMm(const LensPathGridProblem& p, std::uint32_t cell) {
  const Vec3i i = pathCellOf(p.grid, cell);
  const float c = static_cast<float>(p.grid.cellVoxels);
  const Vec3f v{static_cast<float>(p.grid.firstVoxel.x) + c * (static_cast<float>(i.x) + 0.5f) + 0.5f,
                static_cast<float>(p.grid.firstVoxel.y) + c * (static_cast<float>(i.y) + 0.5f) + 0.5f,
                static_cast<float>(p.grid.firstVoxel.z) + c * (static_cast<float>(i.z) + 0.5f) + 0.5f};
  return v * p.spacingMm;
}

bool pathCellAtMm(const LensPathGridProblem& p, Vec3f pointMm, std::uint32_t& cell) {
  const Vec3f v = pointMm / p.spacingMm;
  const float c = static_cast<float>(p.grid.cellVoxels);
  const int x = floorToInt((v.x - 0.5f - static_cast<float>(p.grid.firstVoxel.x)) / c);
  const int y = floorToInt((v.y - 0.5f - static_cast<float>(p.grid.firstVoxel.y)) / c);
  const int z = floorToInt((v.z - 0.5f - static_cast<float>(p.grid.firstVoxel.z)) / c);
  if (!(std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z)) || !pathCellInside(p.grid, x, y, z)) return false;
  cell = pathCellIndex(p.grid, x, y, z);
  return true;
}

void classifyLensPathGridCpu(const Volume& volume, const LensPathGridProblem& p, LensPathGridField& f) {
  const std::uint32_t n = p.cellCount();
  std::vector<float> cellMin, cellMax;
  switch (volume.type()) {
    case VoxelType::kUint8: cellRawRanges<std::uint8_t>(volume, p.grid, cellMin, cellMax); break;
    case VoxelType::kUint16: cellRawRanges<std::uint16_t>(volume, p.grid, cellMin, cellMax); break;
    case VoxelType::kFloat32: cellRawRanges<float>(volume, p.grid, cellMin, cellMax); break;
  }
  const PathClassifier classifier = p.classifier();
  f.levels.resize(n);
  for (std::uint32_t i = 0; i < n; ++i) f.levels[i] = classifyPathCell(classifier, cellMin[i], cellMax[i]);
  for (std::uint32_t i : p.targetCells) f.levels[i] = kPathLevelTarget;

  // Chebyshev distance to the nearest wall, up to kClearanceCells: grow the walls one cell at a time.
  constexpr int kFar = LensPathGridLimits::kClearanceCells + 1;
  std::vector<std::uint8_t> distance(n), mask(n), grown(n);
  for (std::uint32_t i = 0; i < n; ++i) distance[i] = f.levels[i] == kPathLevelWall ? 0 : kFar;
  const Vec3i cells = p.grid.cells;
  const std::size_t sx = 1, sy = static_cast<std::size_t>(cells.x), sz = sy * static_cast<std::size_t>(cells.y);
  for (int step = 1; step < kFar; ++step) {
    for (std::uint32_t i = 0; i < n; ++i) mask[i] = distance[i] < step ? 1 : 0;
    // Dilation by the 26-neighbourhood, one axis at a time.
    const std::size_t strides[3] = {sx, sy, sz};
    const int lengths[3] = {cells.x, cells.y, cells.z};
    for (int axis = 0; axis < 3; ++axis) {
      const std::size_t stride = strides[axis];
      for (std::uint32_t i = 0; i < n; ++i) {
        const int along = static_cast<int>((i / stride) % static_cast<std::size_t>(lengths[axis]));
        std::uint8_t v = mask[i];
        if (along > 0) v |= mask[i - stride];
        if (along + 1 < lengths[axis]) v |= mask[i + stride];
        grown[i] = v;
      }
      mask.swap(grown);
    }
    for (std::uint32_t i = 0; i < n; ++i)
      if (mask[i] && distance[i] > step) distance[i] = static_cast<std::uint8_t>(step);
  }
  f.multipliers.resize(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    const std::uint8_t level = f.levels[i];
    std::uint16_t m = p.levelMultiplier[level];
    if (level != kPathLevelWall && level != kPathLevelTarget && distance[i] < kFar) {
      m = static_cast<std::uint16_t>(m + p.clearanceMultiplier[distance[i]]);
    }
    f.multipliers[i] = m;
  }
}

LensPathGridField solveLensPathGridCpu(const Volume& volume, const LensPathGridProblem& p) {
  LensPathGridField f;
  classifyLensPathGridCpu(volume, p, f);
  const std::uint32_t n = p.cellCount();
  f.costs.assign(n, kPathUnreached);
  const PathGrid& g = p.grid;
  // Estimate of the remaining cost: 0.9 of the straight-line length to the goal's centre. The 10 % slack keeps
  // it consistent (never more than a move's cost of change per move) despite rounding.
  const Vec3i goal = pathCellOf(g, p.goalCell);
  auto axisSquares = [&](int count, int goalAt, float spacingAxis) {
    std::vector<double> sq(static_cast<std::size_t>(count));
    const double unit = g.cellVoxels * double(spacingAxis) / p.voxelMm * kPathCostPerVoxel;
    for (int i = 0; i < count; ++i) sq[static_cast<std::size_t>(i)] = ((i - goalAt) * unit) * ((i - goalAt) * unit);
    return sq;
  };
  const std::vector<double> hx = axisSquares(g.cells.x, goal.x, p.spacingMm.x),
                            hy = axisSquares(g.cells.y, goal.y, p.spacingMm.y),
                            hz = axisSquares(g.cells.z, goal.z, p.spacingMm.z);
  auto estimate = [&](int x, int y, int z) {
    return static_cast<std::uint32_t>(0.9 * std::sqrt(hx[static_cast<std::size_t>(x)] + hy[static_cast<std::size_t>(y)] +
                                                      hz[static_cast<std::size_t>(z)]));
  };
  auto multiplierAt = [&](int x, int y, int z) -> std::uint16_t {
    return pathCellInside(g, x, y, z) ? f.multipliers[pathCellIndex(g, x, y, z)] : kPathWallMultiplier;
  };
  RadixHeap open;
  for (const PathSeed& s : p.seeds) {
    if (f.multipliers[s.cell] == kPathWallMultiplier || s.cost >= f.costs[s.cell]) continue;
    f.costs[s.cell] = s.cost;
    const Vec3i c = pathCellOf(g, s.cell);
    open.push(pathCostAdd(s.cost, estimate(c.x, c.y, c.z)), s.cell);
  }
  // Settle every cell whose estimate through it does not exceed the goal's cost, ties included, so that every
  // cell on any cheapest path has its exact cost (the tracing and the GPU's field agree then).
  while (!open.empty()) {
    const auto [key, cell] = open.pop();
    if (key > f.costs[p.goalCell]) break;
    const Vec3i a = pathCellOf(g, cell);
    const std::uint32_t cost = f.costs[cell];
    if (key != pathCostAdd(cost, estimate(a.x, a.y, a.z))) continue;  // a stale entry
    ++f.work;
    for (int m = 0; m < kPathMoves; ++m) {
      const Vec3i o = pathMoveOffset(m);
      const int bx = a.x + o.x, by = a.y + o.y, bz = a.z + o.z;
      if (!pathCellInside(g, bx, by, bz)) continue;
      const std::uint32_t b = pathCellIndex(g, bx, by, bz);
      const std::uint16_t mb = f.multipliers[b];
      if (mb == kPathWallMultiplier) continue;
      const std::uint32_t next = pathCostAdd(cost, pathMoveCost(p.moveLength[static_cast<std::size_t>(m)], mb));
      if (next >= f.costs[b]) continue;
      if (!pathMoveClear(multiplierAt, a, o)) continue;
      f.costs[b] = next;
      open.push(pathCostAdd(next, estimate(bx, by, bz)), b);
    }
  }
  f.goalCost = f.costs[p.goalCell];
  return f;
}

std::vector<std::uint32_t> tracePathCells(const LensPathGridProblem& p, const LensPathGridField& f) {
  std::vector<std::uint32_t> path;
  if (f.costs.size() != p.cellCount() || f.costs[p.goalCell] == kPathUnreached) return path;
  const PathGrid& g = p.grid;
  auto multiplierAt = [&](int x, int y, int z) -> std::uint16_t {
    return pathCellInside(g, x, y, z) ? f.multipliers[pathCellIndex(g, x, y, z)] : kPathWallMultiplier;
  };
  auto seedCost = [&](std::uint32_t cell) {
    const auto it = std::lower_bound(p.seeds.begin(), p.seeds.end(), cell,
                                     [](const PathSeed& s, std::uint32_t c) { return s.cell < c; });
    return it != p.seeds.end() && it->cell == cell ? it->cost : kPathUnreached;
  };
  std::uint32_t cur = p.goalCell;
  path.push_back(cur);
  // Costs fall strictly along the way (every move costs at least its length), so this ends within n steps.
  for (std::uint32_t steps = 0; steps < p.cellCount(); ++steps) {
    const std::uint32_t cost = f.costs[cur];
    if (seedCost(cur) == cost) {
      std::reverse(path.begin(), path.end());
      return path;
    }
    const Vec3i b = pathCellOf(g, cur);
    const std::uint16_t mb = f.multipliers[cur];
    bool found = false;
    for (int m = 0; m < kPathMoves && !found; ++m) {
      const Vec3i o = pathMoveOffset(m);
      const Vec3i a{b.x - o.x, b.y - o.y, b.z - o.z};
      if (!pathCellInside(g, a.x, a.y, a.z)) continue;
      const std::uint32_t ai = pathCellIndex(g, a.x, a.y, a.z);
      if (f.costs[ai] == kPathUnreached || f.multipliers[ai] == kPathWallMultiplier) continue;
      if (pathCostAdd(f.costs[ai], pathMoveCost(p.moveLength[static_cast<std::size_t>(m)], mb)) != cost) continue;
      if (!pathMoveClear(multiplierAt, a, o)) continue;
      cur = ai;
      found = true;
    }
    if (!found) throw LensPathError("lens path: the cost field has no predecessor for a cell on the path");
    path.push_back(cur);
  }
  throw LensPathError("lens path: tracing the cost field did not reach a seed");
}

GridLeg gridLeg(const LensPathGridProblem& p, const LensPathGridField& f, Vec3f fromMm, Vec3f toMm) {
  GridLeg leg;
  const Vec3f delta = toMm - fromMm;
  const double lengthTotal = lengthMm(delta);
  const double unitsPerMm = kPathCostPerVoxel / double(p.voxelMm);
  if (!(lengthTotal > 0.0)) {
    leg.open = std::isfinite(lengthTotal);
    return leg;
  }
  const Vec3f dir = delta * static_cast<float>(1.0 / lengthTotal);
  const Vec3f extent = Vec3f{static_cast<float>(p.grid.volumeDims.x), static_cast<float>(p.grid.volumeDims.y),
                             static_cast<float>(p.grid.volumeDims.z)} * p.spacingMm;
  const SlabHit hit = intersectBox(fromMm, dir, Vec3f{0, 0, 0}, extent);
  const double t0 = std::clamp(double(hit.tNear), 0.0, lengthTotal), t1 = std::clamp(double(hit.tFar), 0.0, lengthTotal);
  const bool crosses = hit.tNear <= hit.tFar && t1 > t0;
  const double inside = crosses ? t1 - t0 : 0.0;
  leg.cost = (lengthTotal - inside) * unitsPerMm;  // outside the volume: clear
  if (inside > 0.0) {
    // Half a cell per step, samples at the steps' middles.
    const double stepMm = 0.5 * p.grid.cellVoxels * p.voxelMm;
    const int steps = std::max(1, static_cast<int>(std::ceil(inside / stepMm)));
    const double step = inside / steps;
    const double stepVoxels = step / p.voxelMm;
    for (int i = 0; i < steps; ++i) {
      const double t = t0 + (i + 0.5) * step;
      std::uint32_t cell;
      if (!pathCellAtMm(p, fromMm + dir * static_cast<float>(t), cell)) return leg;  // inside the volume, unknown
      const std::uint16_t m = f.multipliers[cell];
      if (m == kPathWallMultiplier) return leg;
      leg.cost += step * unitsPerMm * m / kPathMultiplierOne;
      leg.opticalDepth += stepVoxels * p.levelOpticalDepth[f.levels[cell]];
    }
  }
  leg.open = true;
  return leg;
}

}  // namespace unveil
