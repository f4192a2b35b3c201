// Brick value ranges and their classification for empty-space skipping.
#include "render/volume/skip_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <type_traits>

namespace unveil {

namespace {
template <typename T>
void brickRangesTyped(const Volume& volume, BrickRanges& out) {
  const T* data = volume.voxels<T>();
  const Vec3i d = volume.dims();
  const int b = out.brickVoxels;
  const float scale = 1.f / (volume.valueMax() - volume.valueMin());
  const float offset = -volume.valueMin() * scale;
  constexpr int kBorder = 2;
  for (int bz = 0; bz < out.bricks.z; ++bz)
    for (int by = 0; by < out.bricks.y; ++by)
      for (int bx = 0; bx < out.bricks.x; ++bx) {
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        const int x0 = std::max(bx * b - kBorder, 0), x1 = std::min((bx + 1) * b + kBorder, d.x);
        const int y0 = std::max(by * b - kBorder, 0), y1 = std::min((by + 1) * b + kBorder, d.y);
        const int z0 = std::max(bz * b - kBorder, 0), z1 = std::min((bz + 1) * b + kBorder, d.z);
        for (int z = z0; z < z1; ++z)
          for (int y = y0; y < y1; ++y) {
            const T* row = data + (static_cast<std::int64_t>(z) * d.y + y) * d.x;
            for (int x = x0; x < x1; ++x) {
              const float v = static_cast<float>(row[x]);
              lo = std::min(lo, v);
              hi = std::max(hi, v);
            }
          }
        const std::size_t i = (static_cast<std::size_t>(bz) * out.bricks.y + by) * out.bricks.x + bx;
        out.minValue[i] = lo * scale + offset;
        out.maxValue[i] = hi * scale + offset;
      }
}
}  // namespace

BrickRanges computeBrickRanges(const Volume& volume, int brickVoxels) {
  BrickRanges r;
  r.brickVoxels = brickVoxels;
  const Vec3i d = volume.dims();
  r.bricks = {(d.x + brickVoxels - 1) / brickVoxels, (d.y + brickVoxels - 1) / brickVoxels,
              (d.z + brickVoxels - 1) / brickVoxels};
  const std::size_t n = static_cast<std::size_t>(r.bricks.x) * r.bricks.y * r.bricks.z;
  r.minValue.resize(n);
  r.maxValue.resize(n);
  switch (volume.type()) {
    case VoxelType::kUint8: brickRangesTyped<std::uint8_t>(volume, r); break;
    case VoxelType::kUint16: brickRangesTyped<std::uint16_t>(volume, r); break;
    case VoxelType::kFloat32: brickRangesTyped<float>(volume, r); break;
  }
  return r;
}

std::vector<std::uint8_t> classifyBricks(const BrickRanges& ranges, const std::vector<Vec4f>& lut) {
  // A brick is occupied when any table entry its value range touches has opacity. Counting the visible entries
  // up to each index answers that in constant time per brick (a 512^3 volume has 262144 bricks, classified
  // again on every transfer-function change), with the same index rounding as maxOpacityInRange.
  std::vector<std::uint8_t> occupied(ranges.minValue.size());
  if (lut.empty()) return occupied;
  std::vector<std::uint32_t> visibleUpTo(lut.size() + 1, 0);
  for (std::size_t i = 0; i < lut.size(); ++i) visibleUpTo[i + 1] = visibleUpTo[i] + (lut[i].w > 0.f ? 1u : 0u);
  const float n = static_cast<float>(lut.size() - 1);
  const long last = static_cast<long>(lut.size() - 1);
  for (std::size_t i = 0; i < occupied.size(); ++i) {
    const long i0 = std::clamp(static_cast<long>(std::floor(std::clamp(ranges.minValue[i], 0.f, 1.f) * n)), 0l, last);
    const long i1 = std::clamp(static_cast<long>(std::ceil(std::clamp(ranges.maxValue[i], 0.f, 1.f) * n)), 0l, last);
    occupied[i] = i1 >= i0 && visibleUpTo[static_cast<std::size_t>(i1) + 1] > visibleUpTo[static_cast<std::size_t>(i0)] ? 1 : 0;
  }
  return occupied;
}

std::vector<std::uint8_t> emptyRadii(const std::vector<std::uint8_t>& occupied, Vec3i bricks) {
  // Two raster passes over the 26-neighbourhood (each taking the half already visited) give the exact chessboard
  // distance: distance = 1 + the smallest distance among the neighbours, 0 on occupied bricks.
  const std::size_t n = static_cast<std::size_t>(bricks.x) * bricks.y * bricks.z;
  if (occupied.size() != n) throw std::invalid_argument("emptyRadii: flag count does not match the brick grid");
  std::vector<std::uint8_t> radius(n);
  for (std::size_t i = 0; i < n; ++i) radius[i] = occupied[i] != 0 ? 0 : static_cast<std::uint8_t>(kMaxEmptyRadius);
  auto at = [&](int x, int y, int z) -> std::uint8_t& {
    return radius[(static_cast<std::size_t>(z) * bricks.y + y) * bricks.x + x];
  };
  auto relax = [&](int x, int y, int z, int sign) {
    std::uint8_t& r = at(x, y, z);
    if (r == 0) return;
    int best = r;
    // The 13 neighbours that come before (sign -1) or after (sign +1) in raster order.
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int order = dz != 0 ? dz : (dy != 0 ? dy : dx);
          if (order != sign) continue;
          const int nx = x + dx, ny = y + dy, nz = z + dz;
          if (nx < 0 || ny < 0 || nz < 0 || nx >= bricks.x || ny >= bricks.y || nz >= bricks.z) continue;
          best = std::min(best, at(nx, ny, nz) + 1);
        }
    r = static_cast<std::uint8_t>(best);
  };
  for (int z = 0; z < bricks.z; ++z)
    for (int y = 0; y < bricks.y; ++y)
      for (int x = 0; x < bricks.x; ++x) relax(x, y, z, -1);
  for (int z = bricks.z - 1; z >= 0; --z)
    for (int y = bricks.y - 1; y >= 0; --y)
      for (int x = bricks.x - 1; x >= 0; --x) relax(x, y, z, 1);
  return radius;
}

namespace {
// Margins, in levels, that keep the 8-bit bound conservative against rounding of the normalised values.
constexpr double kCellLevelMargin = 1e-3;

double levelOf(double value, double scale, double offset) {
  const double v = (value * scale + offset) * kCellLevels + kCellLevelMargin;
  // NaN and values above the range take the top level: never clear.
  return v <= 0.0 ? 0.0 : (v < kCellLevels ? std::ceil(v) : kCellLevels);
}

template <typename T>
void quantizeUpward(const Volume& volume, std::vector<std::uint8_t>& levels) {
  const T* data = volume.voxels<T>();
  const double scale = 1.0 / (static_cast<double>(volume.valueMax()) - volume.valueMin());
  const double offset = -static_cast<double>(volume.valueMin()) * scale;
  if constexpr (std::is_integral_v<T>) {
    // Every raw value's level once, then one lookup per voxel.
    std::vector<std::uint8_t> table(static_cast<std::size_t>(std::numeric_limits<T>::max()) + 1);
    for (std::size_t raw = 0; raw < table.size(); ++raw) {
      table[raw] = static_cast<std::uint8_t>(levelOf(static_cast<double>(raw), scale, offset));
    }
    for (std::size_t i = 0; i < levels.size(); ++i) levels[i] = table[data[i]];
  } else {
    for (std::size_t i = 0; i < levels.size(); ++i) {
      levels[i] = static_cast<std::uint8_t>(levelOf(static_cast<double>(data[i]), scale, offset));
    }
  }
}

// level[x] = max(level[x], level[x + stride]) along one axis of length n, the last index keeping its own.
void maxWithNext(std::vector<std::uint8_t>& levels, Vec3i dims, int axis) {
  const std::size_t sx = 1, sy = static_cast<std::size_t>(dims.x), sz = sy * dims.y;
  const std::size_t stride = axis == 0 ? sx : (axis == 1 ? sy : sz);
  const int n = axis == 0 ? dims.x : (axis == 1 ? dims.y : dims.z);
  std::uint8_t* d = levels.data();
  for (int z = 0; z < dims.z; ++z)
    for (int y = 0; y < dims.y; ++y) {
      const int along = axis == 0 ? 0 : (axis == 1 ? y : z);
      if (along + 1 >= n) continue;
      std::uint8_t* row = d + z * sz + y * sy;
      const int count = axis == 0 ? dims.x - 1 : dims.x;
      // Rows are read one index ahead before being written, so ascending order reads original values.
      for (int x = 0; x < count; ++x) row[x] = std::max(row[x], row[x + stride]);
    }
}
}  // namespace

namespace {
// out[x] = min(row[x - 1], row[x], row[x + 1]), the ends taking what exists.
void minOfThree(const std::uint8_t* __restrict row, int n, std::uint8_t* __restrict out) {
  if (n == 1) {
    out[0] = row[0];
    return;
  }
  out[0] = std::min(row[0], row[1]);
  for (int x = 1; x < n - 1; ++x) out[x] = std::min(row[x - 1], std::min(row[x], row[x + 1]));
  out[n - 1] = std::min(row[n - 2], row[n - 1]);
}

// One raster pass of the chamfer transform with unit weights over the 26-neighbourhood (the 13 neighbours that
// come before in the pass's order): exact for the chessboard distance after a forward and a backward pass.
// The finished plane's 3x3 minima are taken once per plane, then per row the row before and, sequentially, the
// cell before in the same row.
void chamferPass(std::vector<std::uint8_t>& d, Vec3i dims, bool forward) {
  const int nx = dims.x, ny = dims.y;
  const std::size_t plane = static_cast<std::size_t>(nx) * ny;
  // rowMin: minOfThree of every row of the plane just finished (then of the current one, row by row);
  // prevMin: the finished plane's minima over three rows, what each row of the next plane sees of it.
  std::vector<std::uint8_t> rowMin(plane), prevMin(plane, static_cast<std::uint8_t>(kMaxClearDistance));
  std::vector<std::uint8_t> best(static_cast<std::size_t>(nx));
  for (int zi = 0; zi < dims.z; ++zi) {
    const int z = forward ? zi : dims.z - 1 - zi;
    std::uint8_t* planeData = d.data() + static_cast<std::size_t>(z) * plane;
    for (int yi = 0; yi < ny; ++yi) {
      const int y = forward ? yi : ny - 1 - yi;
      std::uint8_t* row = planeData + static_cast<std::size_t>(y) * nx;
      const std::uint8_t* fromPlane = prevMin.data() + static_cast<std::size_t>(y) * nx;
      const int yPrev = forward ? y - 1 : y + 1;
      if (yPrev >= 0 && yPrev < ny) {
        const std::uint8_t* fromRow = rowMin.data() + static_cast<std::size_t>(yPrev) * nx;
        for (int x = 0; x < nx; ++x) best[x] = std::min(fromPlane[x], fromRow[x]);
      } else {
        std::copy(fromPlane, fromPlane + nx, best.begin());
      }
      for (int x = 0; x < nx; ++x) {
        const int via = best[x] + 1;
        row[x] = static_cast<std::uint8_t>(std::min<int>(row[x], via));
      }
      if (forward) {
        for (int x = 1; x < nx; ++x) row[x] = static_cast<std::uint8_t>(std::min<int>(row[x], row[x - 1] + 1));
      } else {
        for (int x = nx - 2; x >= 0; --x) row[x] = static_cast<std::uint8_t>(std::min<int>(row[x], row[x + 1] + 1));
      }
      minOfThree(row, nx, rowMin.data() + static_cast<std::size_t>(y) * nx);
    }
    // The plane is final: what the next plane's rows see of it.
    for (int y = 0; y < ny; ++y) {
      std::uint8_t* out = prevMin.data() + static_cast<std::size_t>(y) * nx;
      const std::uint8_t* mid = rowMin.data() + static_cast<std::size_t>(y) * nx;
      std::copy(mid, mid + nx, out);
      for (int dy : {-1, 1}) {
        if (y + dy < 0 || y + dy >= ny) continue;
        const std::uint8_t* other = rowMin.data() + static_cast<std::size_t>(y + dy) * nx;
        for (int x = 0; x < nx; ++x) out[x] = std::min(out[x], other[x]);
      }
    }
  }
}
}  // namespace

std::vector<std::uint8_t> clearCellDistances(const CellMaxima& cells, int clearLevel) {
  std::vector<std::uint8_t> d(cells.levels.size());
  for (std::size_t i = 0; i < d.size(); ++i) {
    d[i] = cells.levels[i] < clearLevel ? static_cast<std::uint8_t>(kMaxClearDistance) : 0;
  }
  if (d.empty()) return d;
  chamferPass(d, cells.dims, true);
  chamferPass(d, cells.dims, false);
  return d;
}

CellMaxima computeCellMaxima(const Volume& volume) {
  CellMaxima cells;
  cells.dims = volume.dims();
  cells.levels.resize(static_cast<std::size_t>(cells.dims.x) * cells.dims.y * cells.dims.z);
  switch (volume.type()) {
    case VoxelType::kUint8: quantizeUpward<std::uint8_t>(volume, cells.levels); break;
    case VoxelType::kUint16: quantizeUpward<std::uint16_t>(volume, cells.levels); break;
    case VoxelType::kFloat32: quantizeUpward<float>(volume, cells.levels); break;
  }
  // The quantisation is monotonic, so the maximum of quantised corners bounds the quantised maximum.
  for (int axis = 0; axis < 3; ++axis) maxWithNext(cells.levels, cells.dims, axis);
  return cells;
}

int clearCellLevel(float visibleFrom) {
  if (!(visibleFrom > 0.f)) return 0;  // also -inf and NaN: every value may be visible
  if (std::isinf(visibleFrom)) return kCellLevels + 1;  // nothing is visible
  // A cell of level L holds values up to L / kCellLevels; it is clear when L < v. The top level also stands for
  // values above the range, so it is never clear while anything is visible.
  const double v = static_cast<double>(visibleFrom) * kCellLevels - kCellLevelMargin;
  return v >= kCellLevels ? kCellLevels : static_cast<int>(std::ceil(v));
}

std::shared_ptr<const std::vector<std::uint8_t>> skipTable(const BrickRanges& ranges, const std::vector<Vec4f>& lut) {
  VisibleEntries visible(lut.size());
  for (std::size_t i = 0; i < lut.size(); ++i) visible[i] = lut[i].w > 0.f;
  return ranges.skipTables->get(visible, [&] {
    std::vector<std::uint8_t> table = classifyBricks(ranges, lut);
    const std::vector<std::uint8_t> radius = emptyRadii(table, ranges.bricks);
    table.insert(table.end(), radius.begin(), radius.end());
    return table;
  });
}

}  // namespace unveil
