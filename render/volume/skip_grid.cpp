// Brick value ranges and their classification for empty-space skipping.
#include "render/volume/skip_grid.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <type_traits>

#include "render/volume/block_loops.h"
#include "render/volume/parallel_ranges.h"
#include "render/volume/table_memory.h"

namespace unveil {

namespace {
// Elements per inner loop of constant length: GCC vectorises such loops at -O2, where it leaves loops of unknown
// length scalar.
constexpr std::size_t kBlock = kBlockElements;

template <typename T>
constexpr T lowestOf() {
  return std::is_floating_point_v<T> ? -std::numeric_limits<T>::infinity() : std::numeric_limits<T>::lowest();
}
template <typename T>
constexpr T highestOf() {
  return std::is_floating_point_v<T> ? std::numeric_limits<T>::infinity() : std::numeric_limits<T>::max();
}

// Separably: per layer of bricks, the minima and maxima over its z span for every voxel of a plane; from those, per
// row of bricks, over its y span for every x; then per brick over its x span. Min and max do not depend on the
// order they are taken in, so each range equals that of a scan of the brick's voxels one by one (where a float
// brick's least value is a zero, its sign may differ; classifyBricks, the ranges' reader, clamps it away).
template <typename T>
void brickRangesTyped(const Volume& volume, BrickRanges& out, int threads) {
  const T* data = volume.voxels<T>();
  const Vec3i d = volume.dims();
  const int b = out.brickVoxels;
  const float scale = 1.f / (volume.valueMax() - volume.valueMin());
  const float offset = -volume.valueMin() * scale;
  constexpr int kBorder = 2;
  const auto nx = static_cast<std::size_t>(d.x);
  const std::size_t plane = nx * static_cast<std::size_t>(d.y);
  const int parts =
      passThreads(threads, out.bricks.z, static_cast<std::int64_t>(volume.voxelCount()), kVoxelsPerPassWorker);
  forEachRange(out.bricks.z, parts, [&](int, std::int64_t bzBegin, std::int64_t bzEnd) {
    std::vector<T> zLo(plane), zHi(plane), yLo(nx), yHi(nx);
    for (auto bz = static_cast<int>(bzBegin); bz < bzEnd; ++bz) {
      const int z0 = std::max(bz * b - kBorder, 0), z1 = std::min((bz + 1) * b + kBorder, d.z);
      std::fill(zLo.begin(), zLo.end(), highestOf<T>());
      std::fill(zHi.begin(), zHi.end(), lowestOf<T>());
      for (int z = z0; z < z1; ++z) {
        const T* p = data + static_cast<std::size_t>(z) * plane;
        minInto(zLo.data(), p, plane);
        maxInto(zHi.data(), p, plane);
      }
      for (int by = 0; by < out.bricks.y; ++by) {
        const int y0 = std::max(by * b - kBorder, 0), y1 = std::min((by + 1) * b + kBorder, d.y);
        std::fill(yLo.begin(), yLo.end(), highestOf<T>());
        std::fill(yHi.begin(), yHi.end(), lowestOf<T>());
        for (int y = y0; y < y1; ++y) {
          minInto(yLo.data(), zLo.data() + static_cast<std::size_t>(y) * nx, nx);
          maxInto(yHi.data(), zHi.data() + static_cast<std::size_t>(y) * nx, nx);
        }
        for (int bx = 0; bx < out.bricks.x; ++bx) {
          const int x0 = std::max(bx * b - kBorder, 0), x1 = std::min((bx + 1) * b + kBorder, d.x);
          T lo = highestOf<T>(), hi = lowestOf<T>();
          for (int x = x0; x < x1; ++x) {
            lo = std::min(lo, yLo[x]);
            hi = std::max(hi, yHi[x]);
          }
          const std::size_t i = (static_cast<std::size_t>(bz) * out.bricks.y + by) * out.bricks.x + bx;
          out.minValue[i] = static_cast<float>(lo) * scale + offset;
          out.maxValue[i] = static_cast<float>(hi) * scale + offset;
        }
      }
    }
  });
}
}  // namespace

BrickRanges computeBrickRanges(const Volume& volume, int brickVoxels, int threads) {
  BrickRanges r;
  r.brickVoxels = brickVoxels;
  const Vec3i d = volume.dims();
  r.bricks = {(d.x + brickVoxels - 1) / brickVoxels, (d.y + brickVoxels - 1) / brickVoxels,
              (d.z + brickVoxels - 1) / brickVoxels};
  const std::size_t n = static_cast<std::size_t>(r.bricks.x) * r.bricks.y * r.bricks.z;
  r.minValue.resize(n);
  r.maxValue.resize(n);
  switch (volume.type()) {
    case VoxelType::kUint8: brickRangesTyped<std::uint8_t>(volume, r, threads); break;
    case VoxelType::kUint16: brickRangesTyped<std::uint16_t>(volume, r, threads); break;
    case VoxelType::kFloat32: brickRangesTyped<float>(volume, r, threads); break;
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

// The voxels [begin, end) quantised upward.
template <typename T>
void quantizeUpward(const Volume& volume, const std::vector<std::uint8_t>& table, std::uint8_t* levels,
                    std::size_t begin, std::size_t end) {
  const T* data = volume.voxels<T>();
  if constexpr (std::is_integral_v<T>) {
    for (std::size_t i = begin; i < end; ++i) levels[i] = table[data[i]];
  } else {
    const double scale = 1.0 / (static_cast<double>(volume.valueMax()) - volume.valueMin());
    const double offset = -static_cast<double>(volume.valueMin()) * scale;
    for (std::size_t i = begin; i < end; ++i) {
      levels[i] = static_cast<std::uint8_t>(levelOf(static_cast<double>(data[i]), scale, offset));
    }
  }
}

// Integers: every raw value's level once, then one lookup per voxel.
template <typename T>
std::vector<std::uint8_t> levelTable(const Volume& volume) {
  std::vector<std::uint8_t> table;
  if constexpr (std::is_integral_v<T>) {
    const double scale = 1.0 / (static_cast<double>(volume.valueMax()) - volume.valueMin());
    const double offset = -static_cast<double>(volume.valueMin()) * scale;
    table.resize(static_cast<std::size_t>(std::numeric_limits<T>::max()) + 1);
    for (std::size_t raw = 0; raw < table.size(); ++raw) {
      table[raw] = static_cast<std::uint8_t>(levelOf(static_cast<double>(raw), scale, offset));
    }
  }
  return table;
}

// One plane's maxima with the next cell along x, then along y: level[x] = max(level[x], level[x + 1]), the last
// index keeping its own. `scratch` holds a row.
void maxWithNextInPlane(std::uint8_t* planeData, int nx, int ny, std::uint8_t* scratch) {
  for (int y = 0; y < ny; ++y) {
    std::uint8_t* row = planeData + static_cast<std::size_t>(y) * nx;
    if (nx > 1) {
      std::copy(row + 1, row + nx, scratch);
      maxInto(row, scratch, static_cast<std::size_t>(nx - 1));
    }
  }
  // Rows ascending: each reads the next row before that row is changed.
  for (int y = 0; y + 1 < ny; ++y) {
    std::uint8_t* row = planeData + static_cast<std::size_t>(y) * nx;
    maxInto(row, row + nx, static_cast<std::size_t>(nx));
  }
}

template <typename T>
void cellMaximaTyped(const Volume& volume, CellMaxima& cells, int threads) {
  const Vec3i d = cells.dims;
  const std::size_t plane = static_cast<std::size_t>(d.x) * d.y;
  const std::vector<std::uint8_t> table = levelTable<T>(volume);
  std::uint8_t* levels = cells.levels.data();
  const auto voxels = static_cast<std::int64_t>(volume.voxelCount());
  const int parts = passThreads(threads, d.z, voxels, kVoxelsPerPassWorker);
  // The quantisation is monotonic, so the maximum of quantised corners bounds the quantised maximum. Within each
  // plane first (the planes are independent), then between planes.
  std::vector<std::vector<std::uint8_t>> scratch(static_cast<std::size_t>(parts), std::vector<std::uint8_t>(d.x));
  forEachRange(d.z, parts, [&](int part, std::int64_t zBegin, std::int64_t zEnd) {
    for (std::int64_t z = zBegin; z < zEnd; ++z) {
      std::uint8_t* p = levels + static_cast<std::size_t>(z) * plane;
      quantizeUpward<T>(volume, table, levels, static_cast<std::size_t>(z) * plane, static_cast<std::size_t>(z + 1) * plane);
      maxWithNextInPlane(p, d.x, d.y, scratch[static_cast<std::size_t>(part)].data());
    }
  });
  // Along z each range of planes ascends, reading the plane after it before that plane changes; the plane after a
  // range's last is another range's first, so it is read from a copy taken before any range starts.
  const int zParts = passThreads(threads, d.z - 1, voxels, kVoxelsPerPassWorker);
  std::vector<std::vector<std::uint8_t>> next(static_cast<std::size_t>(zParts));
  for (int part = 0; part < zParts; ++part) {
    const std::int64_t end = rangeOf(d.z - 1, zParts, part).second;
    const std::uint8_t* after = levels + static_cast<std::size_t>(end) * plane;
    next[static_cast<std::size_t>(part)].assign(after, after + plane);
  }
  runWorkers(zParts, [&](int worker, int workers) {
    // Fewer workers than parts: each takes the parts w, w + workers, ...
    for (int part = worker; part < zParts; part += workers) {
      const auto [begin, end] = rangeOf(d.z - 1, zParts, part);
      for (std::int64_t z = begin; z < end; ++z) {
        std::uint8_t* p = levels + static_cast<std::size_t>(z) * plane;
        const std::uint8_t* after = z + 1 == end ? next[static_cast<std::size_t>(part)].data() : p + plane;
        maxInto(p, after, plane);
      }
    }
  });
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
  const auto inner = static_cast<std::size_t>(n - 2);
  std::copy(row + 1, row + n - 1, out + 1);
  minInto(out + 1, row, inner);
  minInto(out + 1, row + 2, inner);
  out[n - 1] = std::min(row[n - 2], row[n - 1]);
}

// acc[x] = min(acc[x], v[x] + 1) in int, as the distance through a neighbour (at most 255 + 1: acc keeps 255).
void minWithNextStep(std::uint8_t* __restrict acc, const std::uint8_t* __restrict v, std::size_t n) {
  std::size_t i = 0;
  for (; i + kBlock <= n; i += kBlock)
    for (std::size_t k = 0; k < kBlock; ++k) {
      acc[i + k] = static_cast<std::uint8_t>(std::min<int>(acc[i + k], v[i + k] + 1));
    }
  for (; i < n; ++i) acc[i] = static_cast<std::uint8_t>(std::min<int>(acc[i], v[i] + 1));
}

// Rows a plane's worker finishes between telling the next plane's worker how far it is.
constexpr int kRowsPerSignal = 8;
// The cells a worker of the wavefront must have before chamferPass splits by its own choice. Every plane passes from
// worker to worker, and on cores busy with renders each hand-off waits for the scheduler: on two busy cores a 256^3
// bag's distances took 2.6 times as long split as on one thread, a 512^3 bag's as long, and only an idle machine
// gains (bench/loaders/unveil_volume_tables_bench), so only tables of a 512^3 bag and more are split.
constexpr std::int64_t kCellsPerWavefrontWorker = std::int64_t{1} << 26;

// One raster pass of the chamfer transform with unit weights over the 26-neighbourhood (the 13 neighbours that
// come before in the pass's order): exact for the chessboard distance after a forward and a backward pass. Per
// row: the minima of the finished plane's three rows around it and of the row before in the same plane, then,
// sequentially, the cell before in the same row. A plane needs of the plane before only its rows up to the one
// after its own, so the planes are handed round the workers in turn and each follows the one before a few rows
// behind (a wavefront): every cell sees exactly what the one-thread pass gives it.
void chamferPass(std::vector<std::uint8_t>& d, Vec3i dims, bool forward, int threads) {
  const int nx = dims.x, ny = dims.y, nz = dims.z;
  const std::size_t plane = static_cast<std::size_t>(nx) * ny;
  const int wanted = passThreads(threads, nz, static_cast<std::int64_t>(plane) * nz, kCellsPerWavefrontWorker);
  // Every buffer before any worker starts: a worker that others wait on must not fail.
  // rowMins: the minOfThree of every row of a plane in flight, plane zi's in rowMins[zi % slots]. Plane zi + 1
  // reads it; plane zi + slots, the next to write it, is taken by the worker that did plane zi + 1, after it.
  const int slots = wanted + 1;
  std::vector<std::vector<std::uint8_t>> rowMins(static_cast<std::size_t>(slots), std::vector<std::uint8_t>(plane));
  std::vector<std::vector<std::uint8_t>> seen(static_cast<std::size_t>(wanted), std::vector<std::uint8_t>(nx));
  std::vector<std::atomic<int>> rowsDone(static_cast<std::size_t>(nz));
  for (auto& r : rowsDone) r.store(0, std::memory_order_relaxed);
  runWorkers(wanted, [&](int worker, int workers) {
    std::uint8_t* best = seen[static_cast<std::size_t>(worker)].data();
    for (int zi = worker; zi < nz; zi += workers) {
      const int z = forward ? zi : nz - 1 - zi;
      std::uint8_t* planeData = d.data() + static_cast<std::size_t>(z) * plane;
      std::uint8_t* rowMin = rowMins[static_cast<std::size_t>(zi % slots)].data();
      const std::uint8_t* before = zi > 0 ? rowMins[static_cast<std::size_t>((zi - 1) % slots)].data() : nullptr;
      std::atomic<int>* beforeDone = zi > 0 ? &rowsDone[static_cast<std::size_t>(zi - 1)] : nullptr;
      std::atomic<int>& done = rowsDone[static_cast<std::size_t>(zi)];
      for (int yi = 0; yi < ny; ++yi) {
        const int y = forward ? yi : ny - 1 - yi;
        std::uint8_t* row = planeData + static_cast<std::size_t>(y) * nx;
        if (before != nullptr) {
          // The plane before's rows y - 1, y and y + 1: its rows up to yi + 1 in pass order.
          const int need = std::min(yi + 2, ny);
          for (int have = beforeDone->load(std::memory_order_acquire); have < need;
               have = beforeDone->load(std::memory_order_acquire)) {
            beforeDone->wait(have, std::memory_order_acquire);
          }
          const std::uint8_t* mid = before + static_cast<std::size_t>(y) * nx;
          std::copy(mid, mid + nx, best);
          for (int dy : {-1, 1}) {
            if (y + dy >= 0 && y + dy < ny) minInto(best, before + static_cast<std::size_t>(y + dy) * nx, static_cast<std::size_t>(nx));
          }
        } else {
          std::fill(best, best + nx, static_cast<std::uint8_t>(kMaxClearDistance));
        }
        const int yPrev = forward ? y - 1 : y + 1;
        if (yPrev >= 0 && yPrev < ny) minInto(best, rowMin + static_cast<std::size_t>(yPrev) * nx, static_cast<std::size_t>(nx));
        minWithNextStep(row, best, static_cast<std::size_t>(nx));
        // The cell before in the row, carried in a register rather than read back from the row just written.
        if (forward) {
          for (int x = 1, last = row[0]; x < nx; ++x) {
            row[x] = static_cast<std::uint8_t>(last = std::min<int>(row[x], last + 1));
          }
        } else {
          for (int x = nx - 2, last = row[nx - 1]; x >= 0; --x) {
            row[x] = static_cast<std::uint8_t>(last = std::min<int>(row[x], last + 1));
          }
        }
        minOfThree(row, nx, rowMin + static_cast<std::size_t>(y) * nx);
        if ((yi + 1) % kRowsPerSignal == 0 || yi + 1 == ny) {
          done.store(yi + 1, std::memory_order_release);
          done.notify_all();
        }
      }
    }
  });
}
}  // namespace

std::vector<std::uint8_t> clearCellDistances(const CellMaxima& cells, int clearLevel, int threads) {
  std::vector<std::uint8_t> d = takeTableMemory<std::uint8_t>(cells.levels.size());
  if (d.empty()) return d;
  const std::uint8_t* levels = cells.levels.data();
  const auto cellCount = static_cast<std::int64_t>(d.size());
  forEachRange(cellCount, passThreads(threads, cells.dims.z, cellCount, kVoxelsPerPassWorker),
               [&](int, std::int64_t begin, std::int64_t end) {
                 std::uint8_t* __restrict out = d.data();
                 auto mark = [&](std::int64_t i) {
                   out[i] = levels[i] < clearLevel ? static_cast<std::uint8_t>(kMaxClearDistance) : 0;
                 };
                 std::int64_t i = begin;
                 for (; i + static_cast<std::int64_t>(kBlock) <= end; i += kBlock)
                   for (std::int64_t k = 0; k < static_cast<std::int64_t>(kBlock); ++k) mark(i + k);
                 for (; i < end; ++i) mark(i);
               });
  chamferPass(d, cells.dims, true, threads);
  chamferPass(d, cells.dims, false, threads);
  return d;
}

CellMaxima computeCellMaxima(const Volume& volume, int threads) {
  CellMaxima cells;
  cells.dims = volume.dims();
  cells.levels = takeTableMemory<std::uint8_t>(static_cast<std::size_t>(cells.dims.x) * cells.dims.y * cells.dims.z);
  if (cells.levels.empty()) return cells;
  switch (volume.type()) {
    case VoxelType::kUint8: cellMaximaTyped<std::uint8_t>(volume, cells, threads); break;
    case VoxelType::kUint16: cellMaximaTyped<std::uint16_t>(volume, cells, threads); break;
    case VoxelType::kFloat32: cellMaximaTyped<float>(volume, cells, threads); break;
  }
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
