// The lens path search's grid on the host: the problem's geometry and tables, the CPU's best-first search, and
// the cell path traced back from a cost field. Compiled with -ffp-contract=off (see render/CMakeLists.txt) so
// that classifyPathCell rounds as the device does.
#include "render/lens/lens_path_grid.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>

#include "render/core/transfer_function.h"
#include "render/volume/host_sampler.h"

namespace unveil {

namespace {

// Multipliers stay well inside 16 bits, so that sums with the clearance's never wrap.
constexpr int kMaxMultiplier = 60000;
// A move whose length is a whole number of units in exact arithmetic keeps that number despite rounding.
constexpr double kLengthRoundingSlack = 1e-9;
// Steps of a leg judged on the grid, in cells.
constexpr double kLegStepCells = 0.5;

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

// Every cell's level from the smallest and largest raw value in its window, one layer of cells at a time (so
// the working set stays a few rows): per voxel row the minima and maxima of the cells' x windows, folded into the
// layer's cells whose y window holds the row.
// Cell by cell, for small cells. With brick flags, only the cells whose windows meet an occupied brick read their
// voxels; the rest are clear (no sample in them can have opacity).
template <typename T>
void classifyCellsDirect(const Volume& volume, const LensPathGridProblem& p, std::vector<std::uint8_t>& levels) {
  const T* data = volume.voxels<T>();
  const PathGrid& g = p.grid;
  const Vec3i d = volume.dims();
  const int c = g.cellVoxels;
  const std::uint32_t n = p.cellCount();
  std::vector<std::uint8_t> touched;
  if (p.occupiedBricks) {
    touched.assign(n, 0);
    const int b = p.brickVoxels;
    // Cells along one axis whose window [first + c i, first + c i + c], clamped to [0, n - 1], meets voxels
    // [lo, hi] of `voxels`: first + c i <= hi and first + c i + c >= lo, and every cell once the clamp reaches that
    // voxel.
    auto floorDiv = [](int a, int q) { return a >= 0 ? a / q : -((-a + q - 1) / q); };
    auto cellsMeeting = [&](int lo, int hi, int first, int count, int voxels, int& i0, int& i1) {
      i0 = lo == 0 ? 0 : -floorDiv(-(lo - first - c), c);
      i1 = hi == voxels - 1 ? count - 1 : floorDiv(hi - first, c);
      i0 = std::max(i0, 0);
      i1 = std::min(i1, count - 1);
      return i0 <= i1;
    };
    const Vec3i lastVoxel{std::min(d.x - 1, g.firstVoxel.x + c * g.cells.x), std::min(d.y - 1, g.firstVoxel.y + c * g.cells.y),
                          std::min(d.z - 1, g.firstVoxel.z + c * g.cells.z)};
    const Vec3i firstVoxel{std::max(0, g.firstVoxel.x), std::max(0, g.firstVoxel.y), std::max(0, g.firstVoxel.z)};
    for (int bz = firstVoxel.z / b; bz <= lastVoxel.z / b; ++bz)
      for (int by = firstVoxel.y / b; by <= lastVoxel.y / b; ++by)
        for (int bx = firstVoxel.x / b; bx <= lastVoxel.x / b; ++bx) {
          if (!(*p.occupiedBricks)[(std::size_t(bz) * p.bricks.y + by) * p.bricks.x + bx]) continue;
          int x0, x1, y0, y1, z0, z1;
          if (!cellsMeeting(bx * b, std::min(bx * b + b - 1, d.x - 1), g.firstVoxel.x, g.cells.x, d.x, x0, x1) ||
              !cellsMeeting(by * b, std::min(by * b + b - 1, d.y - 1), g.firstVoxel.y, g.cells.y, d.y, y0, y1) ||
              !cellsMeeting(bz * b, std::min(bz * b + b - 1, d.z - 1), g.firstVoxel.z, g.cells.z, d.z, z0, z1)) {
            continue;
          }
          for (int z = z0; z <= z1; ++z)
            for (int y = y0; y <= y1; ++y) {
              std::uint8_t* row = touched.data() + pathCellIndex(g, 0, y, z);
              std::fill(row + x0, row + x1 + 1, std::uint8_t{1});
            }
        }
  }
  const PathClassifier classifier = p.classifier();
  constexpr float kInf = std::numeric_limits<float>::infinity();
  if (c == 1) {
    // One-voxel cells: windows are pairs of neighbours per axis. Per voxel row the minima and maxima of the
    // x pairs, then of two rows of two planes; rows of cells that meet no occupied brick are clear outright.
    const int cx = g.cells.x;
    std::vector<int> ix(static_cast<std::size_t>(cx) + 1);
    for (int k = 0; k <= cx; ++k) ix[static_cast<std::size_t>(k)] = std::clamp(g.firstVoxel.x + k, 0, d.x - 1);
    std::vector<float> pairMin(4 * static_cast<std::size_t>(cx)), pairMax(pairMin.size());
    for (int cz = 0; cz < g.cells.z; ++cz) {
      const int zs[2] = {std::clamp(g.firstVoxel.z + cz, 0, d.z - 1), std::clamp(g.firstVoxel.z + cz + 1, 0, d.z - 1)};
      for (int cy = 0; cy < g.cells.y; ++cy) {
        std::uint8_t* out = levels.data() + pathCellIndex(g, 0, cy, cz);
        if (!touched.empty()) {
          const std::uint8_t* t = touched.data() + pathCellIndex(g, 0, cy, cz);
          if (std::find(t, t + cx, std::uint8_t{1}) == t + cx) {
            std::fill(out, out + cx, std::uint8_t{0});
            continue;
          }
        }
        const int ys[2] = {std::clamp(g.firstVoxel.y + cy, 0, d.y - 1), std::clamp(g.firstVoxel.y + cy + 1, 0, d.y - 1)};
        for (int r = 0; r < 4; ++r) {
          const T* row = data + (static_cast<std::int64_t>(zs[r / 2]) * d.y + ys[r % 2]) * d.x;
          float* mn = pairMin.data() + static_cast<std::size_t>(r) * cx;
          float* mx = pairMax.data() + static_cast<std::size_t>(r) * cx;
          for (int k = 0; k < cx; ++k) {
            const float a = static_cast<float>(row[ix[static_cast<std::size_t>(k)]]);
            const float b = static_cast<float>(row[ix[static_cast<std::size_t>(k) + 1]]);
            if constexpr (std::is_floating_point_v<T>) {
              if (a != a || b != b) {
                mn[k] = -kInf;
                mx[k] = kInf;
                continue;
              }
            }
            mn[k] = std::min(a, b);
            mx[k] = std::max(a, b);
          }
        }
        for (int k = 0; k < cx; ++k) {
          const float lo = std::min(std::min(pairMin[std::size_t(k)], pairMin[std::size_t(cx + k)]),
                                    std::min(pairMin[std::size_t(2 * cx + k)], pairMin[std::size_t(3 * cx + k)]));
          const float hi = std::max(std::max(pairMax[std::size_t(k)], pairMax[std::size_t(cx + k)]),
                                    std::max(pairMax[std::size_t(2 * cx + k)], pairMax[std::size_t(3 * cx + k)]));
          out[k] = classifyPathCell(classifier, lo, hi);
        }
      }
    }
    return;
  }
  std::uint32_t i = 0;
  for (int cz = 0; cz < g.cells.z; ++cz) {
    const int z0 = std::clamp(g.firstVoxel.z + c * cz, 0, d.z - 1), z1 = std::clamp(g.firstVoxel.z + c * cz + c, 0, d.z - 1);
    for (int cy = 0; cy < g.cells.y; ++cy) {
      const int y0 = std::clamp(g.firstVoxel.y + c * cy, 0, d.y - 1), y1 = std::clamp(g.firstVoxel.y + c * cy + c, 0, d.y - 1);
      for (int cx = 0; cx < g.cells.x; ++cx, ++i) {
        if (!touched.empty() && !touched[i]) {
          levels[i] = 0;
          continue;
        }
        const int x0 = std::clamp(g.firstVoxel.x + c * cx, 0, d.x - 1), x1 = std::clamp(g.firstVoxel.x + c * cx + c, 0, d.x - 1);
        float lo = kInf, hi = -kInf;
        bool unknown = false;
        for (int z = z0; z <= z1; ++z)
          for (int y = y0; y <= y1; ++y) {
            const T* row = data + (static_cast<std::int64_t>(z) * d.y + y) * d.x;
            for (int x = x0; x <= x1; ++x) {
              const float v = static_cast<float>(row[x]);
              if constexpr (std::is_floating_point_v<T>) {
                if (v != v) unknown = true;
              }
              lo = std::min(lo, v);
              hi = std::max(hi, v);
            }
          }
        if (unknown) {
          lo = -kInf;
          hi = kInf;
        }
        levels[i] = classifyPathCell(classifier, lo, hi);
      }
    }
  }
}

template <typename T>
void classifyCells(const Volume& volume, const LensPathGridProblem& p, std::vector<std::uint8_t>& levels) {
  const T* data = volume.voxels<T>();
  const PathGrid& g = p.grid;
  const Vec3i d = volume.dims();
  const int c = g.cellVoxels;
  const int cx = g.cells.x, cy = g.cells.y;
  const int wx = c * cx + 1, wy = c * cy + 1;
  std::vector<int> ix(static_cast<std::size_t>(wx)), iy(static_cast<std::size_t>(wy));
  for (int k = 0; k < wx; ++k) ix[static_cast<std::size_t>(k)] = std::clamp(g.firstVoxel.x + k, 0, d.x - 1);
  for (int k = 0; k < wy; ++k) iy[static_cast<std::size_t>(k)] = std::clamp(g.firstVoxel.y + k, 0, d.y - 1);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  std::vector<float> layerMin(static_cast<std::size_t>(cx) * cy), layerMax(layerMin.size());
  std::vector<float> rowMin(static_cast<std::size_t>(cx)), rowMax(rowMin.size());
  const PathClassifier classifier = p.classifier();
  const bool interiorX = g.firstVoxel.x >= 0 && g.firstVoxel.x + c * cx <= d.x - 1;
  for (int cz = 0; cz < g.cells.z; ++cz) {
    std::fill(layerMin.begin(), layerMin.end(), kInf);
    std::fill(layerMax.begin(), layerMax.end(), -kInf);
    for (int k = 0; k <= c; ++k) {
      const int z = std::clamp(g.firstVoxel.z + c * cz + k, 0, d.z - 1);
      for (int y = 0; y < wy; ++y) {
        const T* row = data + (static_cast<std::int64_t>(z) * d.y + iy[static_cast<std::size_t>(y)]) * d.x;
        if (interiorX && c == 1) {
          // The common case, cells of one voxel inside the volume: windows are neighbouring pairs.
          const T* r = row + g.firstVoxel.x;
          for (int i = 0; i < cx; ++i) {
            float a = static_cast<float>(r[i]), b = static_cast<float>(r[i + 1]);
            if constexpr (std::is_floating_point_v<T>) {
              if (a != a || b != b) {
                rowMin[static_cast<std::size_t>(i)] = -kInf;
                rowMax[static_cast<std::size_t>(i)] = kInf;
                continue;
              }
            }
            rowMin[static_cast<std::size_t>(i)] = std::min(a, b);
            rowMax[static_cast<std::size_t>(i)] = std::max(a, b);
          }
        } else
        for (int i = 0; i < cx; ++i) {
          float lo = kInf, hi = -kInf;
          const int* window = ix.data() + static_cast<std::size_t>(i * c);
          for (int j = 0; j <= c; ++j) {
            const float v = static_cast<float>(row[window[j]]);  // clamped like the sampler
            if constexpr (std::is_floating_point_v<T>) {
              if (v != v) {  // NaN: nothing is known of this cell
                lo = -kInf;
                hi = kInf;
                break;
              }
            }
            lo = std::min(lo, v);
            hi = std::max(hi, v);
          }
          rowMin[static_cast<std::size_t>(i)] = lo;
          rowMax[static_cast<std::size_t>(i)] = hi;
        }
        // Row y lies in the y windows of cells y / c and, on a window boundary, y / c - 1.
        for (int j = std::max(0, (y - 1) / c); j <= std::min(cy - 1, y / c); ++j) {
          float* mn = layerMin.data() + static_cast<std::size_t>(j) * cx;
          float* mx = layerMax.data() + static_cast<std::size_t>(j) * cx;
          for (int i = 0; i < cx; ++i) {
            mn[i] = std::min(mn[i], rowMin[static_cast<std::size_t>(i)]);
            mx[i] = std::max(mx[i], rowMax[static_cast<std::size_t>(i)]);
          }
        }
      }
    }
    std::uint8_t* out = levels.data() + pathCellIndex(g, 0, 0, cz);
    for (std::size_t i = 0; i < layerMin.size(); ++i) out[i] = classifyPathCell(classifier, layerMin[i], layerMax[i]);
  }
}

}  // namespace

LensPathProbe makeLensPathProbe(const Volume& volume, const BrickRanges* ranges, const std::vector<Vec4f>& lut,
                                Vec3f targetMm, Vec3f axis, const std::optional<BoxMm>& ownWithin,
                                TargetRegionCache* regions) {
  LensPathProbe probe;
  probe.volume = &volume;
  probe.lut = lut;
  probe.region = growTargetRegion(volume, lut, targetMm, axis, ownWithin, regions);
  if (ranges != nullptr && ranges->minValue.size() == std::size_t(ranges->bricks.x) * ranges->bricks.y * ranges->bricks.z) {
    std::vector<std::uint32_t> visibleUpTo(lut.size() + 1, 0);
    for (std::size_t i = 0; i < lut.size(); ++i) visibleUpTo[i + 1] = visibleUpTo[i] + (lut[i].w > 0.f ? 1u : 0u);
    const float n = static_cast<float>(lut.size() - 1);
    const long last = static_cast<long>(lut.size() - 1);
    auto flags = std::make_shared<std::vector<std::uint8_t>>(ranges->minValue.size());
    for (std::size_t i = 0; i < flags->size(); ++i) {
      const float lo = ranges->minValue[i], hi = ranges->maxValue[i];
      if (!(lo == lo) || !(hi == hi)) {
        (*flags)[i] = 1;
        continue;
      }
      const long i0 = std::clamp(static_cast<long>(std::floor(std::clamp(lo, 0.f, 1.f) * n)) - 1, 0l, last);
      const long i1 = std::clamp(static_cast<long>(std::ceil(std::clamp(hi, 0.f, 1.f) * n)) + 1, 0l, last);
      (*flags)[i] = visibleUpTo[static_cast<std::size_t>(i1) + 1] > visibleUpTo[static_cast<std::size_t>(i0)] ? 1 : 0;
    }
    probe.occupied = std::move(flags);
    probe.bricks = ranges->bricks;
    probe.brickVoxels = ranges->brickVoxels;
  }
  return probe;
}

SegmentTrace traceSegment(const LensPathProbe& probe, Vec3f fromMm, Vec3f toMm, float gathered, bool stopAtWall,
                          float stopAbove) {
  SegmentTrace trace;
  trace.opacity = gathered;
  const Volume& volume = *probe.volume;
  const float lengthTotal = length(toMm - fromMm);
  if (!(lengthTotal > 0.f)) return trace;
  const Vec3f dir = (toMm - fromMm) / lengthTotal;
  const Vec3f extent = volume.extentMm();
  const SlabHit hit = intersectBox(fromMm, dir, Vec3f{0, 0, 0}, extent);
  const float t0 = std::max(hit.tNear, 0.f), t1 = std::min(hit.tFar, lengthTotal);
  if (!(t0 < t1)) return trace;
  const Vec3f spacing = volume.spacingMm();
  const Vec3f toVoxel = Vec3f{1, 1, 1} / spacing;
  const float stepMm = kTraceStepVoxels * minComponent(spacing);
  const TransferFunctionView table{probe.lut.data(), static_cast<int>(probe.lut.size())};
  const std::uint8_t* occupied = probe.occupied ? probe.occupied->data() : nullptr;
  const float toBrick = 1.f / static_cast<float>(probe.brickVoxels);
  const Vec3f voxelDir = dir * toVoxel;
  const Vec3f inverse = nudgedReciprocal(voxelDir);
  // Samples at t0 + (k + 0.5) * step, their count fixed up front: the loop ends whatever the rounding.
  const std::int64_t count = static_cast<std::int64_t>(std::ceil((t1 - t0) / stepMm));
  withHostSampler(volume, [&](const auto& sampler) {
    for (std::int64_t k = 0; k < count;) {
      const float t = t0 + (static_cast<float>(k) + 0.5f) * stepMm;
      const Vec3f v = (fromMm + dir * t) * toVoxel;
      if (occupied != nullptr) {
        const int bx = floorToInt(v.x * toBrick), by = floorToInt(v.y * toBrick), bz = floorToInt(v.z * toBrick);
        if (bx >= 0 && by >= 0 && bz >= 0 && bx < probe.bricks.x && by < probe.bricks.y && bz < probe.bricks.z &&
            occupied[(std::size_t(bz) * probe.bricks.y + by) * probe.bricks.x + bx] == 0) {
          // No sample in this brick has opacity: go on from its exit.
          const float b = static_cast<float>(probe.brickVoxels);
          const float ex = (static_cast<float>(inverse.x > 0.f ? bx + 1 : bx) * b - v.x) * inverse.x;
          const float ey = (static_cast<float>(inverse.y > 0.f ? by + 1 : by) * b - v.y) * inverse.y;
          const float ez = (static_cast<float>(inverse.z > 0.f ? bz + 1 : bz) * b - v.z) * inverse.z;
          const float exit = t + std::max(0.f, std::min(ex, std::min(ey, ez)));
          const auto next = static_cast<std::int64_t>(std::ceil((exit - t0) / stepMm - 0.5f));
          k = std::max(k + 1, next);
          continue;
        }
      }
      ++k;
      if (!probe.region.empty &&
          regionContainsVoxel(probe.region, floorToInt(v.x), floorToInt(v.y), floorToInt(v.z))) {
        continue;
      }
      const float alpha = std::min(lookupTransferFunction(table, sampler.sample(v)).w, kMaxSampleOpacity);
      if (alpha >= kPathWallOpacity && !trace.wall) {
        trace.wall = true;
        trace.wallAtMm = t;
        if (stopAtWall) return;
      }
      if (!(alpha > 0.f)) continue;
      const float stepAlpha = 1.f - std::pow(1.f - alpha, kTraceStepVoxels);
      trace.opacity += (1.f - trace.opacity) * stepAlpha;
      trace.opticalDepth += -std::log(1.0 - double(stepAlpha));
      if (trace.opacity > stopAbove) return;
    }
  });
  return trace;
}

LensPathGridProblem makeLensPathGridProblem(const LensPathProbe& probe, Vec3f eyeMm, Vec3f targetMm, float widen) {
  if (!finite(eyeMm) || !finite(targetMm)) throw LensPathError("lens path: the eye and the target must be finite");
  const std::vector<Vec4f>& lut = probe.lut;
  if (lut.size() < 2 || lut.size() > (1u << (kPathLevelTableRows - 1))) {
    throw LensPathError("lens path: the transfer function table needs 2 to " +
                        std::to_string(1 << (kPathLevelTableRows - 1)) + " entries");
  }
  using Limits = LensPathGridLimits;
  const Volume& volume = *probe.volume;
  const TargetRegion& region = probe.region;
  LensPathGridProblem p;
  const Vec3f spacing = volume.spacingMm();
  const Vec3i dims = volume.dims();
  const Vec3f extent = volume.extentMm();
  p.spacingMm = spacing;
  p.voxelMm = minComponent(spacing);

  // Along the axis: where it enters the volume, and the first wall on it before the target.
  const Vec3f axis = normalize(targetMm - eyeMm);
  const float distance = length(targetMm - eyeMm);
  const SlabHit hit = intersectBox(eyeMm, axis, Vec3f{0, 0, 0}, extent);
  const float entry = std::clamp(hit.tNear, 0.f, distance);
  const SegmentTrace onAxis = traceSegment(probe, eyeMm, targetMm, 0.f, true, 2.f);
  const float blockedAt = onAxis.wall ? std::max(onAxis.wallAtMm, entry) : entry;
  const float depthVoxels = (distance - blockedAt) / p.voxelMm;
  if (!(widen >= 1.f && widen <= Limits::kMaxWiden)) throw LensPathError("lens path: the grid's widening is out of range");
  const float marginMm =
      widen * std::max(static_cast<float>(Limits::kMinMarginVoxels), Limits::kMarginFraction * depthVoxels) * p.voxelMm;
  const Vec3f frontMm = eyeMm + axis * std::max(entry, blockedAt - marginMm);
  const Vec3f loMm = maxVec(minVec(frontMm, targetMm) - Vec3f{marginMm, marginMm, marginMm}, Vec3f{0, 0, 0});
  const Vec3f hiMm = minVec(maxVec(frontMm, targetMm) + Vec3f{marginMm, marginMm, marginMm}, extent);
  const Vec3f lo = loMm / spacing, hi = hiMm / spacing;  // voxel coordinates

  int c = 1;
  AxisCells ax, ay, az;
  for (;; c *= 2) {
    ax = axisCells(lo.x, hi.x, c);
    ay = axisCells(lo.y, hi.y, c);
    az = axisCells(lo.z, hi.z, c);
    const std::uint64_t n = std::uint64_t(ax.count) * std::uint64_t(ay.count) * std::uint64_t(az.count);
    if (n <= Limits::kMaxCells || c == Limits::kMaxCellVoxels) break;
  }
  // Too large even at the coarsest cells: keep the block that fits, centred between the target and the front,
  // the target inside it.
  const std::uint64_t total = std::uint64_t(ax.count) * std::uint64_t(ay.count) * std::uint64_t(az.count);
  if (total > Limits::kMaxCells) {
    const int side = static_cast<int>(std::cbrt(static_cast<double>(Limits::kMaxCells)));
    auto crop = [&](AxisCells& a, float targetV, float frontV) {
      if (a.count <= side) return;
      const float span = static_cast<float>(side * c);
      const float wanted = 0.5f * (targetV + frontV) - 0.5f * span;
      const float start = std::clamp(wanted, targetV + static_cast<float>(c) - span, targetV - static_cast<float>(c));
      a.first = static_cast<int>(std::floor(start));
      a.count = side;
    };
    const Vec3f targetV = targetMm / spacing, frontV = frontMm / spacing;
    crop(ax, targetV.x, frontV.x);
    crop(ay, targetV.y, frontV.y);
    crop(az, targetV.z, frontV.z);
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
    p.levelMultiplier[static_cast<std::size_t>(q)] =
        static_cast<std::uint16_t>(std::min(std::lround(m), static_cast<long>(kMaxMultiplier)));
  }
  p.levelMultiplier[kPathLevelTarget] = static_cast<std::uint16_t>(std::lround(kPathMultiplierOne * Limits::kTargetCostFactor));
  p.levelMultiplier[kPathLevelWall] = kPathWallMultiplier;
  // Next to a wall a path pays one more length, two cells away half of one, three away an eighth.
  p.clearanceMultiplier = {0, kPathMultiplierOne, kPathMultiplierOne / 2, kPathMultiplierOne / 8};
  for (int m = 0; m < kPathMoves; ++m) {
    const Vec3i o = pathMoveOffset(m);
    const double dx = o.x * double(spacing.x), dy = o.y * double(spacing.y), dz = o.z * double(spacing.z);
    const double units = c * std::sqrt(dx * dx + dy * dy + dz * dz) / p.voxelMm * kPathCostPerVoxel;
    p.moveLength[static_cast<std::size_t>(m)] = static_cast<std::uint32_t>(std::ceil(units - kLengthRoundingSlack));
  }

  // The target's cells: every cell whose window holds a voxel of the (dilated) region.
  const std::uint32_t n = p.cellCount();
  std::vector<std::uint8_t> isTarget(n, 0);
  // Windows [first + c i, first + c (i + 1)] that hold voxel `voxel`: i from ceil(rel / c) - 1 to floor(rel / c).
  auto cellRange = [&](int voxel, int first, int count, int& i0, int& i1) {
    const int rel = voxel - first;
    if (rel < 0) return false;
    i0 = std::max(0, (rel + c - 1) / c - 1);
    i1 = std::min(rel / c, count - 1);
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
  auto cellAxis = [&](float v, int first, int count) {
    return std::clamp(static_cast<int>(std::floor((v - 0.5f - static_cast<float>(first)) / static_cast<float>(c))), 0,
                      count - 1);
  };
  const Vec3f targetV = targetMm / spacing;
  p.goalCell = pathCellIndex(p.grid, cellAxis(targetV.x, ax.first, ax.count), cellAxis(targetV.y, ay.first, ay.count),
                             cellAxis(targetV.z, az.first, az.count));
  isTarget[p.goalCell] = 1;
  for (std::uint32_t i = 0; i < n; ++i)
    if (isTarget[i]) p.targetCells.push_back(i);

  // Seeds: the eye's own cell when it is inside the grid; else the layer of cells across the axis a little
  // before its first wall (an even spread of at most kMaxSeedLines), those whose line to the eye meets no wall
  // and gathers little. A seed costs its line's length plus the line's material as a cell of it would cost.
  // Seeding there rather than on the grid's faces keeps the search out of the free space in front, which every
  // path would cross alike.
  const float unitsPerMm = kPathCostPerVoxel / p.voxelMm;
  const Vec3f gridLo = (Vec3f{static_cast<float>(ax.first), static_cast<float>(ay.first), static_cast<float>(az.first)} +
                        Vec3f{0.5f, 0.5f, 0.5f}) * spacing;
  const Vec3f gridHi = (Vec3f{static_cast<float>(ax.first + c * ax.count), static_cast<float>(ay.first + c * ay.count),
                              static_cast<float>(az.first + c * az.count)} + Vec3f{0.5f, 0.5f, 0.5f}) * spacing;
  const bool eyeInGrid = eyeMm.x >= gridLo.x && eyeMm.y >= gridLo.y && eyeMm.z >= gridLo.z && eyeMm.x < gridHi.x &&
                         eyeMm.y < gridHi.y && eyeMm.z < gridHi.z;
  std::vector<std::uint32_t> seedCost(n, kPathUnreached);
  auto trySeed = [&](std::uint32_t cell) {
    if (seedCost[cell] != kPathUnreached) return;
    const Vec3f center = pathCellCenterMm(p, cell);
    const SegmentTrace line = traceSegment(probe, eyeMm, center, 0.f, true, Limits::kMaxSeedOpacity);
    if (line.wall || line.opacity > Limits::kMaxSeedOpacity) return;
    const double units = unitsPerMm * lengthMm(center - eyeMm) +
                         kPathCostPerVoxel * Limits::kOpacityCostPerDepth * line.opticalDepth;
    seedCost[cell] = static_cast<std::uint32_t>(std::ceil(std::min(units, double(kPathUnreached / 4))));
  };
  if (eyeInGrid) {
    const Vec3f eyeV = eyeMm / spacing;
    trySeed(pathCellIndex(p.grid, cellAxis(eyeV.x, ax.first, ax.count), cellAxis(eyeV.y, ay.first, ay.count),
                          cellAxis(eyeV.z, az.first, az.count)));
  } else {
    const float seedDepth = std::max(entry, blockedAt - widen * Limits::kSeedMarginVoxels * p.voxelMm);
    // Half a cell's extent along the axis: the layer is one cell thick and has no holes.
    const float half = 0.5f * static_cast<float>(c) *
                       (std::fabs(axis.x) * spacing.x + std::fabs(axis.y) * spacing.y + std::fabs(axis.z) * spacing.z);
    std::vector<std::uint32_t> layer;
    for (std::uint32_t cell = 0; cell < n; ++cell) {
      if (std::fabs(dot(pathCellCenterMm(p, cell) - eyeMm, axis) - seedDepth) <= half) layer.push_back(cell);
    }
    const std::size_t stride = (layer.size() + Limits::kMaxSeedLines - 1) / Limits::kMaxSeedLines;
    for (std::size_t k = stride / 2; k < layer.size(); k += std::max<std::size_t>(stride, 1)) trySeed(layer[k]);
  }
  for (std::uint32_t i = 0; i < n; ++i)
    if (seedCost[i] != kPathUnreached) p.seeds.push_back({i, seedCost[i]});
  if (probe.occupied && volume.type() != VoxelType::kFloat32) {
    p.occupiedBricks = probe.occupied;
    p.bricks = probe.bricks;
    p.brickVoxels = probe.brickVoxels;
  }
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
  f.levels.resize(n);
  // Small cells one by one (most are clear where bricks say so), larger ones by layers of shared rows.
  constexpr int kDirectCellVoxels = 2;
  const bool direct = p.grid.cellVoxels <= kDirectCellVoxels;
  switch (volume.type()) {
    case VoxelType::kUint8:
      direct ? classifyCellsDirect<std::uint8_t>(volume, p, f.levels) : classifyCells<std::uint8_t>(volume, p, f.levels);
      break;
    case VoxelType::kUint16:
      direct ? classifyCellsDirect<std::uint16_t>(volume, p, f.levels) : classifyCells<std::uint16_t>(volume, p, f.levels);
      break;
    case VoxelType::kFloat32:
      direct ? classifyCellsDirect<float>(volume, p, f.levels) : classifyCells<float>(volume, p, f.levels);
      break;
  }
  for (std::uint32_t i : p.targetCells) f.levels[i] = kPathLevelTarget;

  // Walls grown by one cell at a time (the 26-neighbourhood as three passes of three-cell maxima, one per axis,
  // eight cells to a word): grown[k] marks the cells within Chebyshev distance k + 1 of a wall.
  constexpr int kCap = LensPathGridLimits::kClearanceCells;
  const Vec3i cells = p.grid.cells;
  const std::size_t nx = std::size_t(cells.x), ny = std::size_t(cells.y), nz = std::size_t(cells.z);
  // out = in | in one stride either way, within blocks of stride * count cells.
  auto pass = [n](const std::vector<std::uint8_t>& in, std::vector<std::uint8_t>& out, std::size_t stride,
                  std::size_t count) {
    const std::size_t block = stride * count;
    for (std::size_t b = 0; b < n; b += block) {
      const std::uint8_t* src = in.data() + b;
      std::uint8_t* dst = out.data() + b;
      if (count == 1) {
        std::copy(src, src + block, dst);
        continue;
      }
      for (std::size_t i = 0; i < stride; ++i) dst[i] = src[i] | src[i + stride];
      for (std::size_t i = block - stride; i < block; ++i) dst[i] = src[i] | src[i - stride];
      std::size_t i = stride;
      for (; i + 8 <= block - stride; i += 8) {
        std::uint64_t here, before, after;
        std::memcpy(&here, src + i, 8);
        std::memcpy(&before, src + i - stride, 8);
        std::memcpy(&after, src + i + stride, 8);
        here |= before | after;
        std::memcpy(dst + i, &here, 8);
      }
      for (; i < block - stride; ++i) dst[i] = src[i] | src[i - stride] | src[i + stride];
    }
  };
  std::vector<std::uint8_t> walls(n), scratch(n);
  for (std::uint32_t i = 0; i < n; ++i) walls[i] = f.levels[i] == kPathLevelWall ? 1 : 0;
  std::vector<std::vector<std::uint8_t>> grown(kCap, std::vector<std::uint8_t>(n));
  for (int k = 0; k < kCap; ++k) {
    const std::vector<std::uint8_t>& from = k == 0 ? walls : grown[static_cast<std::size_t>(k - 1)];
    std::vector<std::uint8_t>& to = grown[static_cast<std::size_t>(k)];
    pass(from, scratch, 1, nx);
    pass(scratch, to, nx, ny);
    pass(to, scratch, nx * ny, nz);
    to.swap(scratch);
  }
  f.multipliers.resize(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    const std::uint8_t level = f.levels[i];
    std::uint16_t m = p.levelMultiplier[level];
    if (level != kPathLevelWall && level != kPathLevelTarget) {
      for (int k = 0; k < kCap; ++k) {
        if (grown[static_cast<std::size_t>(k)][i]) {
          m = static_cast<std::uint16_t>(m + p.clearanceMultiplier[static_cast<std::size_t>(k + 1)]);
          break;
        }
      }
    }
    f.multipliers[i] = m;
  }
}

LensPathGridField solveLensPathGridCpu(const Volume& volume, const LensPathGridProblem& p) {
  LensPathGridField f;
  classifyLensPathGridCpu(volume, p, f);
  const std::uint32_t n = p.cellCount();
  const PathGrid& g = p.grid;
  // The search runs on copies framed by a border of walls, so that its inner loop needs no bounds checks.
  const int px = g.cells.x + 2, py = g.cells.y + 2, pz = g.cells.z + 2;
  const std::int64_t rowStride = px, planeStride = std::int64_t(px) * py;
  auto padded = [&](int x, int y, int z) { return (std::int64_t(z + 1) * py + (y + 1)) * px + (x + 1); };
  std::vector<std::uint16_t> multiplier(std::size_t(planeStride) * pz, kPathWallMultiplier);
  std::vector<std::uint32_t> cost(multiplier.size(), kPathUnreached);
  for (int z = 0; z < g.cells.z; ++z)
    for (int y = 0; y < g.cells.y; ++y) {
      const std::uint16_t* from = f.multipliers.data() + pathCellIndex(g, 0, y, z);
      std::copy(from, from + g.cells.x, multiplier.begin() + padded(0, y, z));
    }
  // Per move: the index step to the neighbour, and the steps to the other cells of the box the move spans
  // (pathMoveClear's cells, a and b aside).
  std::int64_t step[kPathMoves];
  std::int64_t corners[kPathMoves][6];
  int cornerCount[kPathMoves];
  for (int m = 0; m < kPathMoves; ++m) {
    const Vec3i o = pathMoveOffset(m);
    step[m] = o.z * planeStride + o.y * rowStride + o.x;
    cornerCount[m] = 0;
    for (int sz = 0; sz <= (o.z != 0); ++sz)
      for (int sy = 0; sy <= (o.y != 0); ++sy)
        for (int sx = 0; sx <= (o.x != 0); ++sx) {
          const bool atA = sx == 0 && sy == 0 && sz == 0;
          const bool atB = sx == (o.x != 0) && sy == (o.y != 0) && sz == (o.z != 0);
          if (atA || atB) continue;
          corners[m][cornerCount[m]++] = sz * o.z * planeStride + sy * o.y * rowStride + sx * o.x;
        }
  }
  // Estimate of the remaining cost: the straight-line length to the goal's centre, shrunk by two cost units
  // per voxel so that after rounding down it still never drops by more than a move costs (consistency).
  const Vec3i goal = pathCellOf(g, p.goalCell);
  const double shrink = 1.0 - 2.0 / kPathCostPerVoxel;
  auto axisSquares = [&](int count, int goalAt, float spacingAxis) {
    std::vector<double> sq(static_cast<std::size_t>(count) + 2);
    const double unit = g.cellVoxels * double(spacingAxis) / p.voxelMm * kPathCostPerVoxel * shrink;
    for (int i = -1; i <= count; ++i) sq[static_cast<std::size_t>(i + 1)] = ((i - goalAt) * unit) * ((i - goalAt) * unit);
    return sq;
  };
  const std::vector<double> hx = axisSquares(g.cells.x, goal.x, p.spacingMm.x),
                            hy = axisSquares(g.cells.y, goal.y, p.spacingMm.y),
                            hz = axisSquares(g.cells.z, goal.z, p.spacingMm.z);
  // Per padded cell, computed when first needed (most cells never are) and kept: the search looks each up on
  // every push and pop. Stored plus one, so that zero means not yet.
  std::vector<std::uint32_t> estimateStore(cost.size(), 0);
  auto estimateOf = [&](std::int64_t i) {
    std::uint32_t& e = estimateStore[std::size_t(i)];
    if (e == 0) {
      const std::int64_t x = i % px, y = (i / px) % py, z = i / planeStride;
      e = 1u + static_cast<std::uint32_t>(std::sqrt(hx[std::size_t(x)] + hy[std::size_t(y)] + hz[std::size_t(z)]));
    }
    return e - 1u;
  };
  // A bucket per key over a window of keys: a consistent estimate never pushes a key below the one being
  // expanded nor more than twice a move's cost (plus one) above it, so the window spans that much. Seeds join
  // once their keys come within the window.
  std::uint16_t maxMultiplier = kPathMultiplierOne;
  for (std::uint16_t m : f.multipliers) maxMultiplier = std::max(maxMultiplier, m);
  std::uint32_t maxMoveCost = 0;
  for (std::uint32_t length : p.moveLength) maxMoveCost = std::max(maxMoveCost, pathMoveCost(length, maxMultiplier));
  const std::uint32_t span = 2 * maxMoveCost + 2;
  // The buckets as lists threaded through one pool of entries (popped entries are reused).
  constexpr std::uint32_t kNone = 0xffffffffu;
  std::vector<std::uint32_t> head(span, kNone), entryCell, entryNext;
  entryCell.reserve(std::size_t(n) / 4);
  entryNext.reserve(std::size_t(n) / 4);
  std::uint32_t freeEntry = kNone;
  auto push = [&](std::uint32_t key, std::uint32_t cell) {
    std::uint32_t e = freeEntry;
    if (e != kNone) {
      freeEntry = entryNext[e];
      entryCell[e] = cell;
    } else {
      e = static_cast<std::uint32_t>(entryCell.size());
      entryCell.push_back(cell);
      entryNext.push_back(kNone);
    }
    std::uint32_t& h = head[key % span];
    entryNext[e] = h;
    h = e;
  };
  std::vector<std::pair<std::uint32_t, std::uint32_t>> seedKeys;  // (key, padded cell), by key
  for (const PathSeed& s : p.seeds) {
    const Vec3i c = pathCellOf(g, s.cell);
    const std::int64_t i = padded(c.x, c.y, c.z);
    if (multiplier[std::size_t(i)] == kPathWallMultiplier || s.cost >= cost[std::size_t(i)]) continue;
    cost[std::size_t(i)] = s.cost;
    seedKeys.push_back({pathCostAdd(s.cost, estimateOf(i)), static_cast<std::uint32_t>(i)});
  }
  std::sort(seedKeys.begin(), seedKeys.end());
  const std::int64_t goalIndex = padded(goal.x, goal.y, goal.z);
  std::size_t queued = 0, nextSeed = 0;
  std::uint32_t current = seedKeys.empty() ? 0 : seedKeys.front().first;
  // Settle every cell whose estimate through it does not exceed the goal's cost, ties included, so that every
  // cell on any cheapest path has its exact cost (the tracing and the GPU's field agree then). Keys only grow
  // and each pushed entry is popped once: the loop ends.
  for (;;) {
    for (; nextSeed < seedKeys.size() && seedKeys[nextSeed].first - current < span; ++nextSeed, ++queued) {
      push(seedKeys[nextSeed].first, seedKeys[nextSeed].second);
    }
    if (queued == 0) {
      if (nextSeed == seedKeys.size()) break;
      current = seedKeys[nextSeed].first;
      continue;
    }
    while (head[current % span] == kNone) ++current;  // every queued key lies in [current, current + span)
    if (current > cost[std::size_t(goalIndex)]) break;
    std::uint32_t& h = head[current % span];
    const std::uint32_t e = h;
    h = entryNext[e];
    entryNext[e] = freeEntry;
    freeEntry = e;
    --queued;
    const std::int64_t a = entryCell[e];
    const std::uint32_t costA = cost[std::size_t(a)];
    if (current != pathCostAdd(costA, estimateOf(a))) continue;  // a stale entry
    ++f.work;
    for (int m = 0; m < kPathMoves; ++m) {
      const std::int64_t b = a + step[m];
      const std::uint16_t mb = multiplier[std::size_t(b)];
      const std::uint32_t costB = cost[std::size_t(b)];
      // Walls, and neighbours no dearer than this cell (most of them, settled already), cannot improve.
      if (mb == kPathWallMultiplier || costB <= costA) continue;
      const std::uint32_t next = pathCostAdd(costA, pathMoveCost(p.moveLength[static_cast<std::size_t>(m)], mb));
      if (next >= costB) continue;
      bool clear = true;
      for (int k = 0; k < cornerCount[m] && clear; ++k) clear = multiplier[std::size_t(a + corners[m][k])] != kPathWallMultiplier;
      if (!clear) continue;
      cost[std::size_t(b)] = next;
      push(pathCostAdd(next, estimateOf(b)), static_cast<std::uint32_t>(b));
      ++queued;
    }
  }
  f.costs.resize(n);
  for (int z = 0; z < g.cells.z; ++z)
    for (int y = 0; y < g.cells.y; ++y) {
      const auto from = cost.begin() + padded(0, y, z);
      std::copy(from, from + g.cells.x, f.costs.begin() + pathCellIndex(g, 0, y, z));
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

GridLeg gridLeg(const LensPathProbe& probe, const LensPathGridProblem& p, const LensPathGridField& f, Vec3f fromMm,
                Vec3f toMm) {
  GridLeg leg;
  const Vec3f delta = toMm - fromMm;
  const double lengthTotal = lengthMm(delta);
  const double unitsPerMm = kPathCostPerVoxel / double(p.voxelMm);
  if (!(lengthTotal > 0.0)) {
    leg.open = std::isfinite(lengthTotal);
    return leg;
  }
  const Vec3f dir = delta * static_cast<float>(1.0 / lengthTotal);
  const PathGrid& g = p.grid;
  const float c = static_cast<float>(g.cellVoxels);
  const Vec3f gridLo = (Vec3f{static_cast<float>(g.firstVoxel.x), static_cast<float>(g.firstVoxel.y),
                              static_cast<float>(g.firstVoxel.z)} + Vec3f{0.5f, 0.5f, 0.5f}) * p.spacingMm;
  const Vec3f gridHi = (Vec3f{static_cast<float>(g.firstVoxel.x) + c * static_cast<float>(g.cells.x),
                              static_cast<float>(g.firstVoxel.y) + c * static_cast<float>(g.cells.y),
                              static_cast<float>(g.firstVoxel.z) + c * static_cast<float>(g.cells.z)} +
                        Vec3f{0.5f, 0.5f, 0.5f}) * p.spacingMm;
  const SlabHit hit = intersectBox(fromMm, dir, gridLo, gridHi);
  const double g0 = std::clamp(double(hit.tNear), 0.0, lengthTotal), g1 = std::clamp(double(hit.tFar), 0.0, lengthTotal);
  const bool crosses = hit.tNear <= hit.tFar && g1 > g0;
  // Outside the grid: the probe's samples.
  auto outside = [&](double t0, double t1) {
    if (!(t1 > t0)) return true;
    const SegmentTrace trace = traceSegment(probe, fromMm + dir * static_cast<float>(t0), fromMm + dir * static_cast<float>(t1),
                                            0.f, true, 1.f);
    if (trace.wall) return false;
    leg.cost += (t1 - t0) * unitsPerMm + kPathCostPerVoxel * LensPathGridLimits::kOpacityCostPerDepth * trace.opticalDepth;
    leg.opticalDepth += trace.opticalDepth;
    return true;
  };
  if (!crosses) {
    leg.open = outside(0.0, lengthTotal);
    return leg;
  }
  if (!outside(0.0, g0) || !outside(g1, lengthTotal)) return leg;
  // Inside: half a cell per step (no cell is passed unseen), samples at the steps' middles.
  const double inside = g1 - g0;
  const double stepMm = kLegStepCells * g.cellVoxels * p.voxelMm;
  const int steps = std::max(1, static_cast<int>(std::ceil(inside / stepMm)));
  const double step = inside / steps;
  const double stepVoxels = step / p.voxelMm;
  for (int i = 0; i < steps; ++i) {
    const double t = g0 + (i + 0.5) * step;
    std::uint32_t cell;
    if (!pathCellAtMm(p, fromMm + dir * static_cast<float>(t), cell)) return leg;
    const std::uint16_t m = f.multipliers[cell];
    if (m == kPathWallMultiplier) return leg;
    leg.cost += step * unitsPerMm * m / kPathMultiplierOne;
    leg.opticalDepth += stepVoxels * p.levelOpticalDepth[f.levels[cell]];
  }
  leg.open = true;
  return leg;
}

}  // namespace unveil
