// Transfer functions: baking control points, presets, range queries and brick tables used by empty-space skipping.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <stdexcept>
#include <utility>

#include "render/volume/skip_grid.h"
#include "render/view/transfer_function_points.h"

namespace unveil {
namespace {

TEST(TransferFunction, BakedTableInterpolatesBetweenPointsAndClampsBeyond) {
  const TransferFunction tf{{{0.25f, Vec4f{1, 0, 0, 0.2f}}, {0.75f, Vec4f{0, 0, 1, 0.6f}}}};
  const auto lut = bakeTransferFunction(tf, 101);
  ASSERT_EQ(lut.size(), 101u);
  EXPECT_FLOAT_EQ(lut[0].x, 1.f);     // before the first point: its value
  EXPECT_FLOAT_EQ(lut[100].z, 1.f);   // after the last: its value
  EXPECT_NEAR(lut[50].x, 0.5f, 1e-5f);  // halfway
  EXPECT_NEAR(lut[50].w, 0.4f, 1e-5f);
  EXPECT_NEAR(lut[25].w, 0.2f, 1e-5f);
  EXPECT_NEAR(lut[75].w, 0.6f, 1e-5f);
}

TEST(TransferFunction, LookupInterpolatesTheTable) {
  const auto lut = bakeTransferFunction({{{0.f, Vec4f{0, 0, 0, 0}}, {1.f, Vec4f{1, 1, 1, 1}}}}, 11);
  const TransferFunctionView view{lut.data(), 11};
  EXPECT_NEAR(lookupTransferFunction(view, 0.33f).w, 0.33f, 1e-5f);
  EXPECT_FLOAT_EQ(lookupTransferFunction(view, -4.f).w, 0.f);
  EXPECT_FLOAT_EQ(lookupTransferFunction(view, 9.f).w, 1.f);
}

TEST(TransferFunction, PresetsExistAndUnknownNamesAreRejected) {
  for (const auto& name : transferFunctionPresetNames()) {
    const TransferFunction tf = transferFunctionPreset(name);
    EXPECT_GE(tf.points.size(), 2u) << name;
    EXPECT_FLOAT_EQ(bakeTransferFunction(tf)[0].w, 0.f) << name << ": air must be clear";
  }
  EXPECT_THROW(transferFunctionPreset("neon"), std::invalid_argument);
}

TEST(TransferFunction, BaggagePaletteColoursByDensity) {
  const auto lut = bakeTransferFunction(transferFunctionPreset("baggage"), 1001);
  const Vec4f organic = lut[300], inorganic = lut[550], metal = lut[950];
  EXPECT_GT(organic.x, organic.z);  // orange: red over blue
  EXPECT_GT(organic.x, 0.8f);
  EXPECT_GT(inorganic.y, inorganic.x);  // green
  EXPECT_GT(inorganic.y, inorganic.z);
  EXPECT_GT(metal.z, metal.x);  // blue
  EXPECT_GT(metal.w, inorganic.w);
  EXPECT_GT(inorganic.w, organic.w);
}

TEST(TransferFunction, MaxOpacityInRangeSeesInteriorPeaks) {
  const auto lut = bakeTransferFunction(
      {{{0.f, Vec4f{0, 0, 0, 0}}, {0.5f, Vec4f{1, 1, 1, 0.7f}}, {0.52f, Vec4f{0, 0, 0, 0}}}}, 1024);
  EXPECT_NEAR(maxOpacityInRange(lut, 0.3f, 0.8f), 0.7f, 0.02f);
  EXPECT_FLOAT_EQ(maxOpacityInRange(lut, 0.6f, 0.9f), 0.f);
  EXPECT_FLOAT_EQ(maxOpacityInRange(lut, 0.0f, 0.0f), 0.f);
}

TEST(TransferFunction, BrickClassificationAgreesWithTheRangeQuery) {
  // Narrow opacity spikes and gaps, and ranges that straddle them, end on them or fall outside [0, 1].
  const auto lut = bakeTransferFunction({{{0.f, Vec4f{0, 0, 0, 0}},
                                          {0.30f, Vec4f{0, 0, 0, 0}},
                                          {0.301f, Vec4f{1, 0, 0, 0.5f}},
                                          {0.302f, Vec4f{0, 0, 0, 0}},
                                          {0.7f, Vec4f{0, 0, 0, 0}},
                                          {0.9f, Vec4f{0, 1, 0, 0.9f}}}},
                                        4096);
  std::mt19937 random(7);
  std::uniform_real_distribution<float> value(-0.1f, 1.1f);
  BrickRanges ranges;
  for (int i = 0; i < 20000; ++i) {
    const float a = value(random), b = value(random);
    ranges.minValue.push_back(std::min(a, b));
    ranges.maxValue.push_back(std::max(a, b));
  }
  ranges.minValue.push_back(0.31f);  // just past the spike
  ranges.maxValue.push_back(0.69f);
  const auto occupied = classifyBricks(ranges, lut);
  ASSERT_EQ(occupied.size(), ranges.minValue.size());
  int visible = 0;
  for (std::size_t i = 0; i < occupied.size(); ++i) {
    const bool expected = maxOpacityInRange(lut, ranges.minValue[i], ranges.maxValue[i]) > 0.f;
    ASSERT_EQ(occupied[i] != 0, expected) << "brick " << i << " [" << ranges.minValue[i] << ", " << ranges.maxValue[i] << "]";
    visible += expected ? 1 : 0;
  }
  EXPECT_EQ(occupied.back(), 0);
  EXPECT_GT(visible, 1000);
  EXPECT_LT(visible, 19000);
}

TEST(Shading, ShininessPowerMatchesPowfForIntegerAndOtherExponents) {
  for (const float e : {0.f, 1.f, 2.f, 3.f, 7.f, 12.f, 32.f, 96.f, 100.f, 1023.f, 1024.f, 2.5f, 2000.f}) {
    for (const float x : {0.f, 0.01f, 0.3f, 0.5f, 0.9f, 0.999f, 1.f}) {
      const float expected = std::pow(x, e);
      EXPECT_NEAR(shininessPower(x, e), expected, 1e-5f * expected + 1e-30f) << x << "^" << e;
    }
  }
}

TEST(SkipGrid, EmptyRadiusIsTheChessboardDistanceToTheNearestOccupiedBrick) {
  const Vec3i bricks{13, 9, 7};
  const int n = bricks.x * bricks.y * bricks.z;
  std::mt19937 random(11);
  std::vector<std::uint8_t> occupied(static_cast<std::size_t>(n), 0);
  for (int i = 0; i < 6; ++i) occupied[random() % static_cast<unsigned>(n)] = 1;
  const auto radius = emptyRadii(occupied, bricks);
  ASSERT_EQ(radius.size(), occupied.size());
  auto coords = [&](int i) { return Vec3i{i % bricks.x, (i / bricks.x) % bricks.y, i / (bricks.x * bricks.y)}; };
  int largest = 0;
  for (int i = 0; i < n; ++i) {
    int expected = kMaxEmptyRadius;
    for (int j = 0; j < n; ++j) {
      if (occupied[static_cast<std::size_t>(j)] == 0) continue;
      const Vec3i a = coords(i), b = coords(j);
      expected = std::min(expected, std::max({std::abs(a.x - b.x), std::abs(a.y - b.y), std::abs(a.z - b.z)}));
    }
    ASSERT_EQ(radius[static_cast<std::size_t>(i)], expected) << "brick " << i;
    largest = std::max(largest, expected);
  }
  EXPECT_GT(largest, 2);  // the grid has room for jumps over several bricks
}

TEST(SkipGrid, EmptyRadiusWithoutOccupiedBricksIsTheCapAndSizesMustMatch) {
  const Vec3i bricks{4, 3, 2};
  const auto radius = emptyRadii(std::vector<std::uint8_t>(24, 0), bricks);
  for (const std::uint8_t r : radius) EXPECT_EQ(r, kMaxEmptyRadius);
  EXPECT_THROW(emptyRadii(std::vector<std::uint8_t>(23, 0), bricks), std::invalid_argument);
}

// A row of three bricks with the given value ranges.
BrickRanges threeBricks(std::vector<float> minValue, std::vector<float> maxValue) {
  BrickRanges ranges;
  ranges.bricks = {3, 1, 1};
  ranges.minValue = std::move(minValue);
  ranges.maxValue = std::move(maxValue);
  return ranges;
}

// Clear below `threshold`, white and opaque at the top.
std::vector<Vec4f> rampFrom(float threshold) {
  return bakeTransferFunction({{{0.f, Vec4f{0, 0, 0, 0}}, {threshold, Vec4f{0, 0, 0, 0}}, {1.f, Vec4f{1, 1, 1, 1}}}});
}

TEST(SkipGrid, TableHoldsTheFlagsThenTheRadii) {
  const BrickRanges ranges = threeBricks({0.f, 0.9f, 0.f}, {0.1f, 1.f, 0.1f});
  const auto table = skipTable(ranges, rampFrom(0.5f));
  EXPECT_EQ(*table, (std::vector<std::uint8_t>{0, 1, 0, 1, 0, 1}));
}

TEST(SkipGrid, TablesAreBuiltOncePerPatternOfVisibleEntries) {
  const BrickRanges ranges = threeBricks({0.f, 0.9f, 0.4f}, {0.1f, 1.f, 0.6f});
  const auto high = rampFrom(0.8f);
  // Other colours and opacities over the same visible entries: the same table, not a new one.
  auto recoloured = high;
  for (Vec4f& e : recoloured) {
    if (e.w > 0.f) e = Vec4f{0.2f, 0.4f, 0.6f, e.w * 0.5f};
  }
  const auto first = skipTable(ranges, high);
  EXPECT_EQ(skipTable(ranges, recoloured), first);
  // A lower threshold makes the middle brick visible: a table of its own.
  const auto low = rampFrom(0.3f);
  const auto other = skipTable(ranges, low);
  EXPECT_NE(other, first);
  EXPECT_EQ(std::vector<std::uint8_t>(other->begin(), other->begin() + 3), (std::vector<std::uint8_t>{0, 1, 1}));
  EXPECT_EQ(std::vector<std::uint8_t>(first->begin(), first->begin() + 3), (std::vector<std::uint8_t>{0, 1, 0}));
  // Both stay cached, and equal what a fresh set of ranges builds.
  EXPECT_EQ(skipTable(ranges, high), first);
  BrickRanges fresh = ranges;
  fresh.skipTables = std::make_shared<RecentValues<VisibleEntries, std::vector<std::uint8_t>>>(kSkipTableCacheSize);
  EXPECT_EQ(*skipTable(fresh, low), *other);
}

}  // namespace
}  // namespace unveil
