// The tile order of render/tile_order.h computed on the card: keys, classes, a stable counting sort.
#include "render/cuda/cuda_tile_order.h"

#include <stdexcept>
#include <string>

#include "render/cuda/cuda_check.h"
#include "render/tile_order.h"

namespace unveil {
namespace {

// Tiles per block of the counting sort; its warps rank their tiles class by class.
constexpr int kOrderBlockTiles = 1024;
constexpr int kOrderWarps = kOrderBlockTiles / 32;
// Threads per class of the one block that turns the blocks' counts into starts, each over a run of blocks.
constexpr int kStartRuns = 16;
// Tiles one band may have: an int indexes each, and so does the place after the last.
constexpr long long kMaxOrderedTiles = (1ll << 30);

struct TileGrid {
  int width = 0, rows = 0, y0 = 0;
  int tileW = 1, tileH = 1;
  int tilesX = 0, tilesY = 0;
  int count = 0;
};

__device__ void tileRect(const TileGrid& g, int tx, int ty, float& x0, float& x1, float& y0, float& y1) {
  x0 = static_cast<float>(tx * g.tileW);
  x1 = static_cast<float>(min((tx + 1) * g.tileW, g.width));
  y0 = static_cast<float>(g.y0 + ty * g.tileH);
  y1 = static_cast<float>(g.y0 + min((ty + 1) * g.tileH, g.rows));
}

// Each tile's key, the longest of its four corner chords (corners shared with neighbours are computed again),
// and the frame's longest key.
__global__ void tileKeysKernel(const __grid_constant__ RenderParams params, TileGrid g, float* keys,
                               std::uint32_t* longestBits) {
  const int i = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
  float key = 0.f;
  if (i < g.count) {
    const int tx = i % g.tilesX, ty = i / g.tilesX;
    float x0, x1, y0, y1;
    tileRect(g, tx, ty, x0, x1, y0, y1);
    key = maxf(maxf(cornerChordMm(params, x0, y0), cornerChordMm(params, x1, y0)),
               maxf(cornerChordMm(params, x0, y1), cornerChordMm(params, x1, y1)));
    keys[i] = key;
  }
  const unsigned bits = __reduce_max_sync(0xffffffffu, __float_as_uint(key));
  if (threadIdx.x % 32 == 0 && bits != 0) atomicMax(longestBits, bits);
}

// Each tile's class, and each block's count of tiles per class.
__global__ void tileClassesKernel(const __grid_constant__ RenderParams params, TileGrid g, const float* keys,
                                  const std::uint32_t* longestBits, std::uint8_t* classes, std::uint32_t* blockCounts) {
  __shared__ unsigned counts[kTileOrderClasses];
  for (int c = static_cast<int>(threadIdx.x); c < kTileOrderClasses; c += blockDim.x) counts[c] = 0;
  __syncthreads();
  const int i = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
  if (i < g.count) {
    const int tx = i % g.tilesX, ty = i / g.tilesX;
    float x0, x1, y0, y1;
    tileRect(g, tx, ty, x0, x1, y0, y1);
    const int c = tileOrderClass(tileMeetsLens(params.lens, x0, x1, y0, y1), keys[i], __uint_as_float(*longestBits));
    classes[i] = static_cast<std::uint8_t>(c);
    atomicAdd(&counts[c], 1u);
  }
  __syncthreads();
  for (int c = static_cast<int>(threadIdx.x); c < kTileOrderClasses; c += blockDim.x) {
    blockCounts[static_cast<std::size_t>(blockIdx.x) * kTileOrderClasses + c] = counts[c];
  }
}

// Turns the blocks' counts into where each block's tiles of each class start in the order: kStartRuns threads a
// class, each over a run of blocks, in one block.
__global__ void classStartsKernel(std::uint32_t* blockCounts, int blocks) {
  __shared__ unsigned runTotals[kStartRuns][kTileOrderClasses];
  __shared__ unsigned classStarts[kTileOrderClasses];
  const int c = static_cast<int>(threadIdx.x) % kTileOrderClasses, run = static_cast<int>(threadIdx.x) / kTileOrderClasses;
  const int perRun = (blocks + kStartRuns - 1) / kStartRuns;
  const int b0 = min(run * perRun, blocks), b1 = min(b0 + perRun, blocks);
  unsigned total = 0;
  for (int b = b0; b < b1; ++b) total += blockCounts[static_cast<std::size_t>(b) * kTileOrderClasses + c];
  runTotals[run][c] = total;
  __syncthreads();
  if (run == 0) {
    unsigned classTotal = 0;
    for (int r = 0; r < kStartRuns; ++r) classTotal += runTotals[r][c];
    classStarts[c] = classTotal;
  }
  __syncthreads();
  unsigned start = 0;
  for (int k = 0; k < c; ++k) start += classStarts[k];
  for (int r = 0; r < run; ++r) start += runTotals[r][c];
  for (int b = b0; b < b1; ++b) {
    std::uint32_t& slot = blockCounts[static_cast<std::size_t>(b) * kTileOrderClasses + c];
    const unsigned n = slot;
    slot = start;
    start += n;
  }
}

// Places each tile: its block's start for its class, plus the tiles of that class before it in the block.
__global__ void placeTilesKernel(TileGrid g, const std::uint8_t* classes, const std::uint32_t* blockStarts,
                                 std::uint32_t* order) {
  __shared__ unsigned warpCounts[kOrderWarps][kTileOrderClasses];
  const int warp = static_cast<int>(threadIdx.x) / 32, lane = static_cast<int>(threadIdx.x) % 32;
  for (int c = lane; c < kTileOrderClasses; c += 32) warpCounts[warp][c] = 0;
  __syncwarp();
  const int i = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
  // Tiles past the end take a class of their own that no real tile has.
  const int c = i < g.count ? classes[i] : kTileOrderClasses;
  const unsigned peers = __match_any_sync(0xffffffffu, c);
  const unsigned before = __popc(peers & ((1u << lane) - 1u));
  if (c < kTileOrderClasses && before == 0) warpCounts[warp][c] = __popc(peers);
  __syncthreads();
  if (c < kTileOrderClasses) {
    unsigned place = blockStarts[static_cast<std::size_t>(blockIdx.x) * kTileOrderClasses + c] + before;
    for (int w = 0; w < warp; ++w) place += warpCounts[w][c];
    const int tx = i % g.tilesX, ty = i / g.tilesX;
    order[place] = tileCode(static_cast<std::uint32_t>(tx), static_cast<std::uint32_t>(ty));
  }
}

}  // namespace

CudaTileOrder::~CudaTileOrder() {
  cudaFree(keys_);
  cudaFree(classes_);
  cudaFree(blockCounts_);
  cudaFree(longest_);
}

void CudaTileOrder::ensure(std::size_t tiles, std::size_t blocks) {
  if (longest_ == nullptr) UNVEIL_CUDA_CHECK(cudaMalloc(&longest_, sizeof(std::uint32_t)));
  if (tiles > tileCapacity_) {
    cudaFree(keys_);
    cudaFree(classes_);
    keys_ = nullptr;
    classes_ = nullptr;
    tileCapacity_ = 0;
    UNVEIL_CUDA_CHECK(cudaMalloc(&keys_, tiles * sizeof(float)));
    UNVEIL_CUDA_CHECK(cudaMalloc(&classes_, tiles));
    tileCapacity_ = tiles;
  }
  if (blocks > blockCapacity_) {
    cudaFree(blockCounts_);
    blockCounts_ = nullptr;
    blockCapacity_ = 0;
    UNVEIL_CUDA_CHECK(cudaMalloc(&blockCounts_, blocks * kTileOrderClasses * sizeof(std::uint32_t)));
    blockCapacity_ = blocks;
  }
}

void CudaTileOrder::orderTiles(const RenderParams& params, RowBand band, int tileW, int tileH, std::uint32_t* order,
                               cudaStream_t stream) {
  if (tileW < 1 || tileH < 1) throw std::invalid_argument("tile order: tiles of at least one pixel a side");
  TileGrid g;
  g.width = params.camera.width;
  g.rows = band.rows() > 0 ? band.rows() : 0;
  g.y0 = band.y0;
  g.tileW = tileW;
  g.tileH = tileH;
  g.tilesX = (g.width + tileW - 1) / tileW;
  g.tilesY = (g.rows + tileH - 1) / tileH;
  if (g.tilesX > kMaxOrderedTilesPerSide || g.tilesY > kMaxOrderedTilesPerSide) {
    throw std::invalid_argument("tile order: " + std::to_string(g.tilesX) + " x " + std::to_string(g.tilesY) +
                                " tiles; at most " + std::to_string(kMaxOrderedTilesPerSide) + " a side");
  }
  // The kernels index tiles with int; a band of more tiles than a grid of blocks holds is refused.
  const long long count = static_cast<long long>(g.tilesX) * g.tilesY;
  if (count > kMaxOrderedTiles) {
    throw std::invalid_argument("tile order: " + std::to_string(count) + " tiles; at most " +
                                std::to_string(kMaxOrderedTiles) + " on the card");
  }
  g.count = static_cast<int>(count);
  if (g.count == 0) return;
  const int blocks = (g.count + kOrderBlockTiles - 1) / kOrderBlockTiles;
  ensure(static_cast<std::size_t>(g.count), static_cast<std::size_t>(blocks));
  UNVEIL_CUDA_CHECK(cudaMemsetAsync(longest_, 0, sizeof(std::uint32_t), stream));
  tileKeysKernel<<<blocks, kOrderBlockTiles, 0, stream>>>(params, g, keys_, longest_);
  tileClassesKernel<<<blocks, kOrderBlockTiles, 0, stream>>>(params, g, keys_, longest_, classes_, blockCounts_);
  classStartsKernel<<<1, kStartRuns * kTileOrderClasses, 0, stream>>>(blockCounts_, blocks);
  placeTilesKernel<<<blocks, kOrderBlockTiles, 0, stream>>>(g, classes_, blockCounts_, order);
  UNVEIL_CUDA_CHECK(cudaGetLastError());
}

}  // namespace unveil
