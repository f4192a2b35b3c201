// Brick value ranges and their classification for empty-space skipping.
#include "render/skip_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "render/transfer_function.h"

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

std::vector<std::uint8_t> skipTable(const BrickRanges& ranges, const std::vector<Vec4f>& lut) {
  std::vector<std::uint8_t> table = classifyBricks(ranges, lut);
  const std::vector<std::uint8_t> radius = emptyRadii(table, ranges.bricks);
  table.insert(table.end(), radius.begin(), radius.end());
  return table;
}

}  // namespace unveil
