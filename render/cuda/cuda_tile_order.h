// The render kernel's tiles ordered dearest first on the card itself (render/tile_order.h's order, no host work).
#pragma once

#include <cuda_runtime.h>

#include <cstddef>
#include <cstdint>

#include "render/core/ray_march.h"
#include "render/frame.h"

namespace unveil {

// Orders the tiles of one band at a time into device memory on a stream, with scratch memory kept between frames.
// The order is tilesLongestFirst's: the same classes from the same functions, and within a class row order.
class CudaTileOrder {
 public:
  CudaTileOrder() = default;
  CudaTileOrder(const CudaTileOrder&) = delete;
  CudaTileOrder& operator=(const CudaTileOrder&) = delete;
  ~CudaTileOrder();

  // Writes the tile codes of `band` (tileW x tileH tiles) to `order` (device memory for every tile of the band)
  // on `stream`; returns at once. Throws std::invalid_argument where tilesLongestFirst would.
  void orderTiles(const RenderParams& params, RowBand band, int tileW, int tileH, std::uint32_t* order,
                  cudaStream_t stream);

 private:
  void ensure(std::size_t tiles, std::size_t blocks);
  float* keys_ = nullptr;                // a tile's longest corner chord
  std::uint8_t* classes_ = nullptr;      // a tile's class
  std::uint32_t* blockCounts_ = nullptr; // per block of tiles and class: its tiles, then where they start
  std::uint32_t* longest_ = nullptr;     // the longest key's bits (keys are >= 0: their bits order as they do)
  std::size_t tileCapacity_ = 0, blockCapacity_ = 0;
};

}  // namespace unveil
