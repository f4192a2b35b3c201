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
  float longest = 0.f;  // every corner is some tile's: the longest corner chord is the longest key
  for (int cy = 0; cy <= tilesY; ++cy) {
    const float py = static_cast<float>(band.y0 + std::min(cy * tileH, rows));
    for (int cx = 0; cx <= tilesX; ++cx) {
      const float c = cornerChordMm(params, static_cast<float>(std::min(cx * tileW, width)), py);
      chord[static_cast<std::size_t>(cy) * cornersX + cx] = c;
      longest = std::max(longest, c);
    }
  }
  std::vector<std::uint8_t> cls(count);
  for (int ty = 0; ty < tilesY; ++ty) {
    const float y0 = static_cast<float>(band.y0 + ty * tileH), y1 = static_cast<float>(band.y0 + std::min((ty + 1) * tileH, rows));
    for (int tx = 0; tx < tilesX; ++tx) {
      const std::size_t c = static_cast<std::size_t>(ty) * cornersX + tx;
      const float key = std::max(std::max(chord[c], chord[c + 1]), std::max(chord[c + cornersX], chord[c + cornersX + 1]));
      const float x0 = static_cast<float>(tx * tileW), x1 = static_cast<float>(std::min((tx + 1) * tileW, width));
      cls[static_cast<std::size_t>(ty) * tilesX + tx] =
          static_cast<std::uint8_t>(tileOrderClass(tileMeetsLens(params.lens, x0, x1, y0, y1), key, longest));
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
