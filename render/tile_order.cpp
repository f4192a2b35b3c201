// Tiles of a frame ordered by the work their rays are likely to take, from the camera and the volume's box.
#include "render/tile_order.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace unveil {

std::vector<std::uint32_t> tilesLongestFirst(const RenderParams& params, RowBand band, int tileW, int tileH) {
  if (tileW < 1 || tileH < 1) throw std::invalid_argument("tile order: tiles of at least one pixel a side");
  const int width = params.camera.width;
  const int rows = std::max(0, band.rows());
  const int tilesX = (width + tileW - 1) / tileW, tilesY = (rows + tileH - 1) / tileH;
  if (tilesX > kMaxOrderedTilesPerSide || tilesY > kMaxOrderedTilesPerSide) {
    throw std::invalid_argument("tile order: " + std::to_string(tilesX) + " x " + std::to_string(tilesY) +
                                " tiles; at most " + std::to_string(kMaxOrderedTilesPerSide) + " a side");
  }
  const std::size_t count = static_cast<std::size_t>(tilesX) * static_cast<std::size_t>(tilesY);
  std::vector<std::uint32_t> order;
  if (count == 0) return order;

  // The chord of the ray through every tile corner (the grid's corners shared by up to four tiles).
  const int cornersX = tilesX + 1;
  std::vector<float> chord(static_cast<std::size_t>(cornersX) * static_cast<std::size_t>(tilesY + 1));
  for (int cy = 0; cy <= tilesY; ++cy) {
    const float py = static_cast<float>(band.y0 + std::min(cy * tileH, rows));
    for (int cx = 0; cx <= tilesX; ++cx) {
      const float px = static_cast<float>(std::min(cx * tileW, width));
      const Vec3f d = rayDirection(params.camera, px, py);
      const SlabHit hit = intersectBox(params.camera.eye, d, Vec3f{0.f, 0.f, 0.f}, params.boxMax);
      const float near = std::max(hit.tNear, 0.f);
      chord[static_cast<std::size_t>(cy) * cornersX + cx] = hit.tFar > near ? hit.tFar - near : 0.f;
    }
  }
  std::vector<float> key(count);
  float longest = 0.f;
  for (int ty = 0; ty < tilesY; ++ty) {
    for (int tx = 0; tx < tilesX; ++tx) {
      const std::size_t c = static_cast<std::size_t>(ty) * cornersX + tx;
      const float k = std::max(std::max(chord[c], chord[c + 1]), std::max(chord[c + cornersX], chord[c + cornersX + 1]));
      key[static_cast<std::size_t>(ty) * tilesX + tx] = k;
      longest = std::max(longest, k);
    }
  }
  // Class 0 the lens's tiles, then the chords from the longest down, the last class the tiles whose corners miss.
  std::vector<std::uint8_t> cls(count);
  const LensFrame& lens = params.lens;
  const bool lensOn = lens.enabled != 0 && lens.weightScale > 0.f && lens.radiusPx > 0.f;
  for (int ty = 0; ty < tilesY; ++ty) {
    const float y0 = static_cast<float>(band.y0 + ty * tileH), y1 = static_cast<float>(band.y0 + std::min((ty + 1) * tileH, rows));
    for (int tx = 0; tx < tilesX; ++tx) {
      const std::size_t i = static_cast<std::size_t>(ty) * tilesX + tx;
      if (lensOn) {
        const float x0 = static_cast<float>(tx * tileW), x1 = static_cast<float>(std::min((tx + 1) * tileW, width));
        const float nx = std::clamp(lens.centerPx.x, x0, x1), ny = std::clamp(lens.centerPx.y, y0, y1);
        const float dx = nx - lens.centerPx.x, dy = ny - lens.centerPx.y;
        if (dx * dx + dy * dy <= lens.radiusPx * lens.radiusPx) {
          cls[i] = 0;
          continue;
        }
      }
      if (!(key[i] > 0.f) || !(longest > 0.f)) {
        cls[i] = kTileOrderClasses - 1;
        continue;
      }
      // Classes 1 to kTileOrderClasses - 2, the longest chord in the first.
      const float share = std::clamp(1.f - key[i] / longest, 0.f, 1.f);
      cls[i] = static_cast<std::uint8_t>(1 + std::min(kTileOrderClasses - 3, static_cast<int>(share * (kTileOrderClasses - 2))));
    }
  }
  std::size_t start[kTileOrderClasses + 1] = {};
  for (const std::uint8_t c : cls) ++start[c + 1];
  for (int c = 0; c < kTileOrderClasses; ++c) start[c + 1] += start[c];
  order.resize(count);
  for (int ty = 0; ty < tilesY; ++ty) {
    for (int tx = 0; tx < tilesX; ++tx) {
      const std::uint8_t c = cls[static_cast<std::size_t>(ty) * tilesX + tx];
      order[start[c]++] = tileCode(static_cast<std::uint32_t>(tx), static_cast<std::uint32_t>(ty));
    }
  }
  return order;
}

}  // namespace unveil
