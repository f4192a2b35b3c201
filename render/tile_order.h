// The order a backend hands out a frame's blocks of pixels in: the dearest first, so that no long ray starts last.
#pragma once

#include <cstdint>
#include <vector>

#include "render/core/ray_march.h"
#include "render/frame.h"

namespace unveil {

// A tile's place in a band, as the render kernel reads it: its column in the low 16 bits, its row (counted in tiles
// from the band's first row) in the high 16.
inline constexpr std::uint32_t tileCode(std::uint32_t tileX, std::uint32_t tileY) { return tileX | tileY << 16; }
// Bands of more tiles a side than this cannot be coded (2^16 - 1 columns of at least one pixel).
inline constexpr int kMaxOrderedTilesPerSide = 0xffff;
// Keys fall into this many classes; within a class the tiles keep their row order (a counting sort, linear in the
// tiles: it runs on the host for every frame).
inline constexpr int kTileOrderClasses = 64;

// The tiles (tileW x tileH pixels) of `band` of the frame `params` draws, each once, dearest first: the tiles that
// meet the lens disk (their rays follow the lens's path and fan out behind it), then the rest by the longest
// chord through the volume's box of the rays through their corners, longest first; tiles whose corner rays all miss
// the box last. An estimate of where the work is, known before the frame from the camera alone: the order changes no
// pixel. Throws std::invalid_argument for tiles of less than a pixel or a band of more than kMaxOrderedTilesPerSide
// tiles a side.
std::vector<std::uint32_t> tilesLongestFirst(const RenderParams& params, RowBand band, int tileW, int tileH);

}  // namespace unveil
