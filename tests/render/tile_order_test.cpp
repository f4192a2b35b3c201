// tilesLongestFirst: every tile of a band once, the lens's first, and the dearest tiles (counted by the per-pixel
// code's own samples) ahead of the cheap ones.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <vector>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/tile_order.h"
#include "render/volume/host_sampler.h"
#include "render_test_util.h"

namespace unveil {
namespace {

const LoadedVolume& bag() {
  static const LoadedVolume volume("demo", makeDemoBag(64));
  return volume;
}

RenderView viewOf(int width, int height, bool lens) {
  RenderView v;
  v.width = width;
  v.height = height;
  const Vec3f size = bag().volume.extentMm();
  v.camera.center = size * 0.5f;
  v.camera.eye = v.camera.center + normalize(Vec3f{0.9f, -1.6f, 0.7f}) * length(size) * 0.75f;
  v.camera.up = Vec3f{0, 0, 1};
  v.camera.fovYDegrees = 40.f;
  if (lens) {
    LensSettings l;
    l.centerPx = Vec2f{0.4f * static_cast<float>(width), 0.55f * static_cast<float>(height)};
    l.radiusPx = 0.15f * static_cast<float>(height);
    l.target = v.camera.center;
    l.standoffMm = 40.f;
    v.lens = l;
  }
  return v;
}

std::uint32_t tileX(std::uint32_t code) { return code & 0xffffu; }
std::uint32_t tileY(std::uint32_t code) { return code >> 16; }

TEST(TileOrder, EveryTileOfTheBandOnce) {
  for (const bool lens : {false, true}) {
    const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, viewOf(203, 117, lens));
    for (const RowBand band : {RowBand{0, 117}, RowBand{13, 70}, RowBand{116, 117}}) {
      const std::vector<std::uint32_t> order = tilesLongestFirst(frame.params, band, 16, 8);
      const std::uint32_t tilesX = (203 + 15) / 16, tilesY = static_cast<std::uint32_t>((band.rows() + 7) / 8);
      ASSERT_EQ(order.size(), tilesX * tilesY);
      const std::set<std::uint32_t> distinct(order.begin(), order.end());
      EXPECT_EQ(distinct.size(), order.size());
      for (const std::uint32_t c : order) {
        EXPECT_LT(tileX(c), tilesX);
        EXPECT_LT(tileY(c), tilesY);
      }
    }
  }
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, viewOf(64, 48, false));
  EXPECT_TRUE(tilesLongestFirst(frame.params, RowBand{5, 5}, 16, 8).empty());
}

TEST(TileOrder, TheLensTilesComeFirst) {
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, viewOf(320, 240, true));
  const LensFrame& lens = frame.params.lens;
  ASSERT_TRUE(lens.enabled);
  const std::vector<std::uint32_t> order = tilesLongestFirst(frame.params, RowBand{0, 240}, 16, 8);
  const auto meetsDisk = [&](std::uint32_t c) {
    const float x0 = 16.f * static_cast<float>(tileX(c)), y0 = 8.f * static_cast<float>(tileY(c));
    const float nx = std::clamp(lens.centerPx.x, x0, x0 + 16.f), ny = std::clamp(lens.centerPx.y, y0, y0 + 8.f);
    return (nx - lens.centerPx.x) * (nx - lens.centerPx.x) + (ny - lens.centerPx.y) * (ny - lens.centerPx.y) <=
           lens.radiusPx * lens.radiusPx;
  };
  std::size_t lensTiles = 0;
  for (const std::uint32_t c : order) lensTiles += meetsDisk(c);
  ASSERT_GT(lensTiles, 4u);
  for (std::size_t i = 0; i < order.size(); ++i) EXPECT_EQ(meetsDisk(order[i]), i < lensTiles) << i;
}

// The order is an estimate; what it must get right is the bulk: the first third of the tiles holds far more of the
// frame's samples than the last third, and the last quarter (the tiles around the bag and at its rim) under a tenth of them.
TEST(TileOrder, TheDearestTilesComeBeforeTheCheapOnes) {
  const int w = 256, h = 160, tw = 16, th = 8;
  RenderView view = viewOf(w, h, false);
  view.emptySpaceSkipping = false;  // every sample of a ray is counted: the chord is what the order estimates
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
  const int tilesX = w / tw, tilesY = h / th;
  std::vector<std::uint64_t> samples(static_cast<std::size_t>(tilesX) * tilesY, 0);
  withHostSampler(bag().volume, [&](const auto& sampler) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        std::uint32_t n = 0;
        renderPixel(frame.params, sampler, x, y, &n);
        samples[static_cast<std::size_t>(y / th) * tilesX + x / tw] += n;
      }
  });
  const std::vector<std::uint32_t> order = tilesLongestFirst(frame.params, RowBand{0, h}, tw, th);
  ASSERT_EQ(order.size(), samples.size());
  const auto of = [&](std::uint32_t c) { return samples[tileY(c) * static_cast<std::uint32_t>(tilesX) + tileX(c)]; };
  const std::size_t third = order.size() / 3;
  std::uint64_t first = 0, last = 0;
  for (std::size_t i = 0; i < third; ++i) first += of(order[i]);
  for (std::size_t i = order.size() - third; i < order.size(); ++i) last += of(order[i]);
  EXPECT_GT(first, 3 * last) << first << " against " << last;
  std::uint64_t total = 0, lastQuarter = 0;
  for (std::size_t i = 0; i < order.size(); ++i) {
    total += of(order[i]);
    if (i >= order.size() - order.size() / 4) lastQuarter += of(order[i]);
  }
  EXPECT_LT(10 * lastQuarter, total) << lastQuarter << " of " << total;
}

TEST(TileOrder, RefusesWhatItCannotCode) {
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, viewOf(64, 48, false));
  EXPECT_THROW(tilesLongestFirst(frame.params, RowBand{0, 48}, 0, 8), std::invalid_argument);
  EXPECT_THROW(tilesLongestFirst(frame.params, RowBand{0, 48}, 16, -1), std::invalid_argument);
  RenderParams wide = frame.params;
  wide.camera.width = kMaxOrderedTilesPerSide + 1;
  EXPECT_THROW(tilesLongestFirst(wide, RowBand{0, 48}, 1, 8), std::invalid_argument);
  EXPECT_NO_THROW(tilesLongestFirst(wide, RowBand{0, 48}, 2, 8));
}

}  // namespace
}  // namespace unveil
