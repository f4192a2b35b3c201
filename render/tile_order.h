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
// tiles).
inline constexpr int kTileOrderClasses = 64;

// The pieces of the order, the same on the host and on the card (render/cuda/cuda_tile_order.h).
// The length of the ray through image point (px, py) inside the volume's box, in front of the eye (0 for a miss).
UNVEIL_HD float cornerChordMm(const RenderParams& params, float px, float py) {
  const Vec3f d = rayDirection(params.camera, px, py);
  const SlabHit hit = intersectBox(params.camera.eye, d, Vec3f{0.f, 0.f, 0.f}, params.boxMax);
  const float near = maxf(hit.tNear, 0.f);
  return hit.tFar > near ? hit.tFar - near : 0.f;
}

// Whether the pixel rectangle [x0, x1] x [y0, y1] meets the lens disk of an open lens.
UNVEIL_HD bool tileMeetsLens(const LensFrame& lens, float x0, float x1, float y0, float y1) {
  if (!(lens.enabled != 0 && lens.weightScale > 0.f && lens.radiusPx > 0.f)) return false;
  const float dx = clampf(lens.centerPx.x, x0, x1) - lens.centerPx.x, dy = clampf(lens.centerPx.y, y0, y1) - lens.centerPx.y;
  return dx * dx + dy * dy <= lens.radiusPx * lens.radiusPx;
}

// A tile's class, 0 first: 0 for the lens's tiles, then by `key` (the longest of its corner chords) against the
// frame's `longest` key, longest first in 1 to kTileOrderClasses - 2; kTileOrderClasses - 1 for corners that all miss.
UNVEIL_HD int tileOrderClass(bool meetsLens, float key, float longest) {
  if (meetsLens) return 0;
  if (!(key > 0.f) || !(longest > 0.f)) return kTileOrderClasses - 1;
  const float share = clampf(1.f - key / longest, 0.f, 1.f);
  const int step = static_cast<int>(share * static_cast<float>(kTileOrderClasses - 2));
  return 1 + (step < kTileOrderClasses - 3 ? step : kTileOrderClasses - 3);
}

// The tiles (tileW x tileH pixels) of `band` of the frame `params` draws, each once, dearest first: the tiles that
// meet the lens disk (their rays follow the lens's path and fan out behind it), then the rest by the longest
// chord through the volume's box of the rays through their corners, longest first; tiles whose corner rays all miss
// the box last. An estimate of where the work is, known before the frame from the camera alone: the order changes no
// pixel. Throws std::invalid_argument for tiles of less than a pixel or a band of more than kMaxOrderedTilesPerSide
// tiles a side.
std::vector<std::uint32_t> tilesLongestFirst(const RenderParams& params, RowBand band, int tileW, int tileH);

}  // namespace unveil
