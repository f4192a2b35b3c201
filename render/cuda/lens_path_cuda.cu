// The lens path grid on the card: cells classified from the resident texture, walls grown for the clearance,
// multipliers, and the cost field by rounds of relaxation over tiles of 8^3 cells held in shared memory. The
// integer costs make the field the exact shortest-path costs whatever the order of updates, so it matches the
// CPU's best-first search on every cell a cheapest path may use.
#include "render/cuda/lens_path_cuda.h"

#include <cuda_runtime.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <string>
#include <vector>

#include "render/backend.h"
#include "render/core/path_grid.h"
#include "render/cuda/cuda_check.h"

namespace unveil {

namespace {

constexpr int kTile = 8;  // cells per tile edge; a block has one thread per cell of its tile
constexpr int kTileCells = kTile * kTile * kTile;
constexpr int kHalo = kTile + 2;  // a tile and one cell around it
constexpr int kHaloCells = kHalo * kHalo * kHalo;
// A tile that has not settled after this many passes runs again in the next round.
constexpr int kMaxTilePasses = 64;
// Every round that changes something lowers some cost; costs are bounded integers, so the rounds end. This bounds
// them for a clear error instead of a hang should that reasoning ever fail.
constexpr int kMaxRelaxRounds = 8192;
constexpr int kRoundsPerCheck = 8;  // rounds queued between two looks at the counters
constexpr int kBlock = 256;         // threads per block of the per-cell kernels
static_assert(LensPathGridLimits::kClearanceCells == 3, "the multiplier kernel reads three grown wall masks");

// What every kernel reads, by value.
struct DeviceTables {
  PathGrid grid;
  PathClassifier classifier;  // levelTable in device memory
  std::uint32_t cellCount = 0;
  std::uint32_t moveLength[kPathMoves];
  std::uint16_t levelMultiplier[256];
  std::uint16_t clearanceMultiplier[LensPathGridLimits::kClearanceCells + 1];
};

template <typename T>
class DeviceArray {
 public:
  DeviceArray() = default;
  DeviceArray(const DeviceArray&) = delete;
  DeviceArray& operator=(const DeviceArray&) = delete;
  ~DeviceArray() { cudaFree(ptr_); }
  T* ensure(std::size_t count) {
    if (count > capacity_) {
      cudaFree(ptr_);
      ptr_ = nullptr;
      capacity_ = 0;
      void* p = nullptr;
      UNVEIL_CUDA_CHECK(cudaMalloc(&p, std::max<std::size_t>(count, 1) * sizeof(T)));
      ptr_ = static_cast<T*>(p);
      capacity_ = count;
    }
    return ptr_;
  }
  T* get() const { return ptr_; }

 private:
  T* ptr_ = nullptr;
  std::size_t capacity_ = 0;
};

__device__ __forceinline__ std::uint32_t threadIndex() { return blockIdx.x * blockDim.x + threadIdx.x; }

template <typename T>
__global__ void classifyKernel(const __grid_constant__ DeviceTables t, cudaTextureObject_t texture,
                               std::uint8_t* levels) {
  const std::uint32_t i = threadIndex();
  if (i >= t.cellCount) return;
  const Vec3i cell = pathCellOf(t.grid, i);
  const int c = t.grid.cellVoxels;
  const Vec3i d = t.grid.volumeDims;
  const Vec3i first{t.grid.firstVoxel.x + c * cell.x, t.grid.firstVoxel.y + c * cell.y, t.grid.firstVoxel.z + c * cell.z};
  float lo = INFINITY, hi = -INFINITY;
  bool unknown = false;
  for (int z = 0; z <= c; ++z) {
    const int vz = min(max(first.z + z, 0), d.z - 1);
    for (int y = 0; y <= c; ++y) {
      const int vy = min(max(first.y + y, 0), d.y - 1);
      for (int x = 0; x <= c; ++x) {
        const int vx = min(max(first.x + x, 0), d.x - 1);
        const float v = static_cast<float>(tex3D<T>(texture, static_cast<float>(vx) + 0.5f, static_cast<float>(vy) + 0.5f,
                                                    static_cast<float>(vz) + 0.5f));
        if (v != v) {
          unknown = true;
        } else {
          lo = fminf(lo, v);
          hi = fmaxf(hi, v);
        }
      }
    }
  }
  if (unknown) {
    lo = -INFINITY;
    hi = INFINITY;
  }
  levels[i] = classifyPathCell(t.classifier, lo, hi);
}

__global__ void markTargetKernel(const std::uint32_t* cells, std::uint32_t count, std::uint8_t* levels) {
  const std::uint32_t i = threadIndex();
  if (i < count) levels[cells[i]] = kPathLevelTarget;
}

__global__ void wallKernel(std::uint32_t n, const std::uint8_t* levels, std::uint8_t* walls) {
  const std::uint32_t i = threadIndex();
  if (i < n) walls[i] = levels[i] == kPathLevelWall ? 1 : 0;
}

// out = the 26-neighbourhood (and the cell) of in, ORed.
__global__ void growKernel(const __grid_constant__ DeviceTables t, const std::uint8_t* in, std::uint8_t* out) {
  const std::uint32_t i = threadIndex();
  if (i >= t.cellCount) return;
  const Vec3i c = pathCellOf(t.grid, i);
  std::uint8_t any = 0;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = c.x + dx, y = c.y + dy, z = c.z + dz;
        if (pathCellInside(t.grid, x, y, z)) any |= in[pathCellIndex(t.grid, x, y, z)];
      }
  out[i] = any;
}

__global__ void multiplierKernel(const __grid_constant__ DeviceTables t, const std::uint8_t* levels,
                                 const std::uint8_t* within1, const std::uint8_t* within2, const std::uint8_t* within3,
                                 std::uint16_t* multipliers) {
  const std::uint32_t i = threadIndex();
  if (i >= t.cellCount) return;
  const std::uint8_t level = levels[i];
  std::uint16_t m = t.levelMultiplier[level];
  if (level != kPathLevelWall && level != kPathLevelTarget) {
    if (within1[i]) {
      m = static_cast<std::uint16_t>(m + t.clearanceMultiplier[1]);
    } else if (within2[i]) {
      m = static_cast<std::uint16_t>(m + t.clearanceMultiplier[2]);
    } else if (within3[i]) {
      m = static_cast<std::uint16_t>(m + t.clearanceMultiplier[3]);
    }
  }
  multipliers[i] = m;
}

__global__ void seedKernel(const PathSeed* seeds, std::uint32_t count, const std::uint16_t* multipliers,
                           std::uint32_t* costs) {
  const std::uint32_t i = threadIndex();
  if (i >= count) return;
  const PathSeed s = seeds[i];  // one entry per cell
  if (multipliers[s.cell] != kPathWallMultiplier) costs[s.cell] = s.cost;
}

// One round over the active tiles: a tile loads its cells and the ring around them, relaxes them pass by pass
// in shared memory until none improves, writes back what improved and wakes itself and its neighbours for the
// next round.
__global__ void __launch_bounds__(kTileCells) relaxKernel(const __grid_constant__ DeviceTables t,
                                                          const std::uint16_t* multipliers, std::uint32_t* costs,
                                                          const std::uint8_t* active, std::uint8_t* nextActive,
                                                          unsigned* changedTiles, Vec3i tiles) {
  const int tile = static_cast<int>(blockIdx.x);
  if (!active[tile]) return;
  const int tx = tile % tiles.x, ty = (tile / tiles.x) % tiles.y, tz = tile / (tiles.x * tiles.y);
  const Vec3i origin{tx * kTile - 1, ty * kTile - 1, tz * kTile - 1};
  __shared__ std::uint32_t sCost[kHaloCells];
  __shared__ std::uint16_t sMultiplier[kHaloCells];
  const int tid = static_cast<int>(threadIdx.x);
  for (int k = tid; k < kHaloCells; k += kTileCells) {
    const int x = origin.x + k % kHalo, y = origin.y + (k / kHalo) % kHalo, z = origin.z + k / (kHalo * kHalo);
    if (pathCellInside(t.grid, x, y, z)) {
      const std::uint32_t g = pathCellIndex(t.grid, x, y, z);
      // Neighbouring tiles may lower these meanwhile; an older value is still an upper bound, and the next
      // round sees the newer one.
      sCost[k] = __ldcg(costs + g);
      sMultiplier[k] = multipliers[g];
    } else {
      sCost[k] = kPathUnreached;
      sMultiplier[k] = kPathWallMultiplier;
    }
  }
  __syncthreads();
  const int lx = tid % kTile + 1, ly = (tid / kTile) % kTile + 1, lz = tid / (kTile * kTile) + 1;
  const int me = (lz * kHalo + ly) * kHalo + lx;
  const std::uint16_t myMultiplier = sMultiplier[me];
  const bool passable = myMultiplier != kPathWallMultiplier;  // cells outside the grid read as walls
  const std::uint32_t before = sCost[me];
  auto multiplierAt = [&](int x, int y, int z) -> std::uint16_t { return sMultiplier[(z * kHalo + y) * kHalo + x]; };
  bool settled = false;
  for (int pass = 0; pass < kMaxTilePasses; ++pass) {
    std::uint32_t best = sCost[me];
    if (passable) {
      for (int m = 0; m < kPathMoves; ++m) {
        const Vec3i o = pathMoveOffset(m);
        const Vec3i a{lx - o.x, ly - o.y, lz - o.z};
        const std::uint32_t costA = sCost[(a.z * kHalo + a.y) * kHalo + a.x];
        if (costA == kPathUnreached || costA >= best) continue;
        const std::uint32_t next = pathCostAdd(costA, pathMoveCost(t.moveLength[m], myMultiplier));
        if (next >= best || !pathMoveClear(multiplierAt, a, o)) continue;
        best = next;
      }
    }
    __syncthreads();  // everyone has read this pass's costs
    const bool improved = best < sCost[me];
    if (improved) sCost[me] = best;
    if (!__syncthreads_or(improved)) {
      settled = true;
      break;
    }
  }
  const bool lowered = passable && sCost[me] < before;
  if (lowered) {
    const Vec3i cell{origin.x + lx, origin.y + ly, origin.z + lz};
    costs[pathCellIndex(t.grid, cell.x, cell.y, cell.z)] = sCost[me];
  }
  const bool tileChanged = __syncthreads_or(lowered) != 0;
  if (tid == 0 && (tileChanged || !settled)) {
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int x = tx + dx, y = ty + dy, z = tz + dz;
          if (x < 0 || y < 0 || z < 0 || x >= tiles.x || y >= tiles.y || z >= tiles.z) continue;
          nextActive[(z * tiles.y + y) * tiles.x + x] = 1;
        }
    atomicAdd(changedTiles, 1u);
  }
}

unsigned blocksFor(std::uint32_t n) { return static_cast<unsigned>((n + kBlock - 1) / kBlock); }

}  // namespace

struct CudaLensPathSolver::Buffers {
  DeviceArray<std::uint8_t> levelTable, levels, walls, within1, within2, within3, active, nextActive;
  DeviceArray<std::uint16_t> multipliers;
  DeviceArray<std::uint32_t> costs, targetCells;
  DeviceArray<PathSeed> seeds;
  DeviceArray<unsigned> changed;
  cudaEvent_t start = nullptr, stop = nullptr;
};

CudaLensPathSolver::CudaLensPathSolver(int device, void* stream)
    : device_(device), stream_(stream), buffers_(std::make_unique<Buffers>()) {
  UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
  UNVEIL_CUDA_CHECK(cudaEventCreate(&buffers_->start));
  UNVEIL_CUDA_CHECK(cudaEventCreate(&buffers_->stop));
}

CudaLensPathSolver::~CudaLensPathSolver() {
  cudaSetDevice(device_);
  if (buffers_->start) cudaEventDestroy(buffers_->start);
  if (buffers_->stop) cudaEventDestroy(buffers_->stop);
}

LensPathGridField CudaLensPathSolver::solve(const CudaPathVolume& volume, const LensPathGridProblem& problem) {
  UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
  cudaStream_t stream = static_cast<cudaStream_t>(stream_);
  Buffers& b = *buffers_;
  const std::uint32_t n = problem.cellCount();
  if (n == 0) throw BackendError("lens path: the grid has no cells");
  if (problem.grid.volumeDims.x != volume.dims.x || problem.grid.volumeDims.y != volume.dims.y ||
      problem.grid.volumeDims.z != volume.dims.z) {
    throw BackendError("lens path: the grid was made for a volume of other dimensions");
  }
  DeviceTables t;
  t.grid = problem.grid;
  t.classifier = problem.classifier();
  t.cellCount = n;
  std::copy(problem.moveLength.begin(), problem.moveLength.end(), t.moveLength);
  std::copy(problem.levelMultiplier.begin(), problem.levelMultiplier.end(), t.levelMultiplier);
  std::copy(problem.clearanceMultiplier.begin(), problem.clearanceMultiplier.end(), t.clearanceMultiplier);
  std::uint8_t* levelTable = b.levelTable.ensure(problem.levelTable.size());
  t.classifier.levelTable = levelTable;

  UNVEIL_CUDA_CHECK(cudaEventRecord(b.start, stream));
  UNVEIL_CUDA_CHECK(cudaMemcpyAsync(levelTable, problem.levelTable.data(), problem.levelTable.size(),
                                    cudaMemcpyHostToDevice, stream));
  std::uint8_t* levels = b.levels.ensure(n);
  const cudaTextureObject_t texture = static_cast<cudaTextureObject_t>(volume.pointTexture);
  switch (volume.type) {
    case VoxelType::kUint8: classifyKernel<unsigned char><<<blocksFor(n), kBlock, 0, stream>>>(t, texture, levels); break;
    case VoxelType::kUint16: classifyKernel<unsigned short><<<blocksFor(n), kBlock, 0, stream>>>(t, texture, levels); break;
    case VoxelType::kFloat32: classifyKernel<float><<<blocksFor(n), kBlock, 0, stream>>>(t, texture, levels); break;
  }
  UNVEIL_CUDA_CHECK(cudaGetLastError());
  const std::uint32_t targets = static_cast<std::uint32_t>(problem.targetCells.size());
  if (targets > 0) {
    std::uint32_t* cells = b.targetCells.ensure(targets);
    UNVEIL_CUDA_CHECK(cudaMemcpyAsync(cells, problem.targetCells.data(), targets * sizeof(std::uint32_t),
                                      cudaMemcpyHostToDevice, stream));
    markTargetKernel<<<blocksFor(targets), kBlock, 0, stream>>>(cells, targets, levels);
    UNVEIL_CUDA_CHECK(cudaGetLastError());
  }
  std::uint8_t* walls = b.walls.ensure(n);
  std::uint8_t* within[3] = {b.within1.ensure(n), b.within2.ensure(n), b.within3.ensure(n)};
  wallKernel<<<blocksFor(n), kBlock, 0, stream>>>(n, levels, walls);
  growKernel<<<blocksFor(n), kBlock, 0, stream>>>(t, walls, within[0]);
  growKernel<<<blocksFor(n), kBlock, 0, stream>>>(t, within[0], within[1]);
  growKernel<<<blocksFor(n), kBlock, 0, stream>>>(t, within[1], within[2]);
  std::uint16_t* multipliers = b.multipliers.ensure(n);
  multiplierKernel<<<blocksFor(n), kBlock, 0, stream>>>(t, levels, within[0], within[1], within[2], multipliers);
  UNVEIL_CUDA_CHECK(cudaGetLastError());

  std::uint32_t* costs = b.costs.ensure(n);
  UNVEIL_CUDA_CHECK(cudaMemsetAsync(costs, 0xff, n * sizeof(std::uint32_t), stream));  // kPathUnreached
  const std::uint32_t seedCount = static_cast<std::uint32_t>(problem.seeds.size());
  if (seedCount > 0) {
    PathSeed* seeds = b.seeds.ensure(seedCount);
    UNVEIL_CUDA_CHECK(cudaMemcpyAsync(seeds, problem.seeds.data(), seedCount * sizeof(PathSeed), cudaMemcpyHostToDevice, stream));
    seedKernel<<<blocksFor(seedCount), kBlock, 0, stream>>>(seeds, seedCount, multipliers, costs);
    UNVEIL_CUDA_CHECK(cudaGetLastError());
  }

  const Vec3i tiles{(problem.grid.cells.x + kTile - 1) / kTile, (problem.grid.cells.y + kTile - 1) / kTile,
                    (problem.grid.cells.z + kTile - 1) / kTile};
  const std::size_t tileCount = std::size_t(tiles.x) * tiles.y * tiles.z;
  std::uint8_t* active = b.active.ensure(tileCount);
  std::uint8_t* nextActive = b.nextActive.ensure(tileCount);
  unsigned* changed = b.changed.ensure(kMaxRelaxRounds);
  UNVEIL_CUDA_CHECK(cudaMemsetAsync(active, seedCount > 0 ? 1 : 0, tileCount, stream));
  UNVEIL_CUDA_CHECK(cudaMemsetAsync(changed, 0, kMaxRelaxRounds * sizeof(unsigned), stream));
  int rounds = 0;
  bool settled = seedCount == 0;
  std::vector<unsigned> counts(kRoundsPerCheck);
  while (!settled) {
    if (rounds + kRoundsPerCheck > kMaxRelaxRounds) {
      throw BackendError("lens path: the cost field did not settle in " + std::to_string(kMaxRelaxRounds) + " rounds");
    }
    for (int r = 0; r < kRoundsPerCheck; ++r) {
      UNVEIL_CUDA_CHECK(cudaMemsetAsync(nextActive, 0, tileCount, stream));
      relaxKernel<<<static_cast<unsigned>(tileCount), kTileCells, 0, stream>>>(t, multipliers, costs, active, nextActive,
                                                                               changed + rounds + r, tiles);
      UNVEIL_CUDA_CHECK(cudaGetLastError());
      std::swap(active, nextActive);
    }
    UNVEIL_CUDA_CHECK(cudaMemcpyAsync(counts.data(), changed + rounds, kRoundsPerCheck * sizeof(unsigned),
                                      cudaMemcpyDeviceToHost, stream));
    UNVEIL_CUDA_CHECK(cudaStreamSynchronize(stream));
    for (int r = 0; r < kRoundsPerCheck && !settled; ++r) {
      if (counts[static_cast<std::size_t>(r)] == 0) {
        settled = true;
        rounds += r + 1;
      }
    }
    if (!settled) rounds += kRoundsPerCheck;
  }

  LensPathGridField field;
  field.levels.resize(n);
  field.multipliers.resize(n);
  field.costs.resize(n);
  UNVEIL_CUDA_CHECK(cudaMemcpyAsync(field.levels.data(), levels, n, cudaMemcpyDeviceToHost, stream));
  UNVEIL_CUDA_CHECK(cudaMemcpyAsync(field.multipliers.data(), multipliers, n * sizeof(std::uint16_t),
                                    cudaMemcpyDeviceToHost, stream));
  UNVEIL_CUDA_CHECK(cudaMemcpyAsync(field.costs.data(), costs, n * sizeof(std::uint32_t), cudaMemcpyDeviceToHost, stream));
  UNVEIL_CUDA_CHECK(cudaEventRecord(b.stop, stream));
  UNVEIL_CUDA_CHECK(cudaStreamSynchronize(stream));
  float ms = 0.f;
  UNVEIL_CUDA_CHECK(cudaEventElapsedTime(&ms, b.start, b.stop));
  timing_.deviceMs = ms;
  timing_.rounds = rounds;
  field.goalCost = field.costs[problem.goalCell];
  field.work = static_cast<std::uint64_t>(rounds);
  return field;
}

}  // namespace unveil
