// Compositing on the CPU: the per-voxel rule with known answers, a hand-made projection into each voxel type, the
// bag left untouched, any thread count giving the same bytes, and projections for another bag refused.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "render/tip/composite_voxel.h"
#include "render/tip/tip_composite.h"
#include "tests/tip/tip_test_util.h"

namespace unveil {
namespace {

TEST(CompositeVoxel, TheDenserWinsAndEdgesBlend) {
  EXPECT_EQ(compositeUnsigned(100, 1000, 0), 100u);
  EXPECT_EQ(compositeUnsigned(100, 1000, 255), 1000u);
  EXPECT_EQ(compositeUnsigned(2000, 1000, 255), 2000u);  // a denser bag voxel stays
  // Half covered: (100 * 128 + 1000 * 127 + 127) / 255 = 548.6 -> 548 (rounded to nearest).
  EXPECT_EQ(compositeUnsigned(100, 1000, 127), (100u * 128u + 1000u * 127u + 127u) / 255u);
  EXPECT_EQ(compositeUnsigned(0, 65535, 1), 257u);
  EXPECT_EQ(compositeFloat(-1000.f, 1965.f, 0), -1000.f);
  EXPECT_EQ(compositeFloat(-1000.f, 1965.f, 255), 1965.f);
  EXPECT_EQ(compositeFloat(3000.f, 1965.f, 200), 3000.f);
  EXPECT_FLOAT_EQ(compositeFloat(-1000.f, 2000.f, 51), -1000.f + 3000.f * 0.2f);
}

// A 3x2x2 box at (4, 5, 6) whose voxels cycle through full, none and partial coverage.
Projection handMade(const Volume& bag, float value) {
  Projection p;
  p.threatName = "test";
  p.bagDims = bag.dims();
  p.bagSpacingMm = bag.spacingMm();
  p.bagType = bag.type();
  p.originVoxel = {4, 5, 6};
  p.sizeVoxels = {3, 2, 2};
  for (int i = 0; i < 12; ++i) {
    p.values.push_back(value);
    p.coverage.push_back(static_cast<std::uint8_t>(i % 3 == 0 ? 255 : i % 3 == 1 ? 0 : 100));
  }
  return p;
}

template <typename T>
void expectHandMade(VoxelType type, float bagValue, float threatValue) {
  Volume bag(type, {12, 12, 12}, {1.5f, 1.5f, 1.5f});
  for (int z = 0; z < 12; ++z)
    for (int y = 0; y < 12; ++y)
      for (int x = 0; x < 12; ++x) bag.setRaw(x, y, z, bagValue);
  const Projection p = handMade(bag, threatValue);
  const std::uint64_t before = test::volumeHash(bag);
  const Volume out = compositeThreat(bag, p, 3);
  EXPECT_EQ(test::volumeHash(bag), before);
  EXPECT_EQ(out.valueMin(), bag.valueMin());
  EXPECT_EQ(out.valueMax(), bag.valueMax());
  for (int z = 0; z < 12; ++z)
    for (int y = 0; y < 12; ++y)
      for (int x = 0; x < 12; ++x) {
        const bool inBox = x >= 4 && x < 7 && y >= 5 && y < 7 && z >= 6 && z < 8;
        const float got = out.rawAt(x, y, z);
        if (!inBox) {
          ASSERT_EQ(got, bagValue);
          continue;
        }
        const int i = ((z - 6) * 2 + (y - 5)) * 3 + (x - 4);
        const unsigned c = p.coverage[static_cast<std::size_t>(i)];
        float expected = 0.f;
        if constexpr (std::is_same_v<T, float>) {
          expected = compositeFloat(bagValue, threatValue, c);
        } else {
          expected = static_cast<float>(compositeUnsigned(static_cast<unsigned>(bagValue), static_cast<unsigned>(threatValue), c));
        }
        ASSERT_EQ(got, expected) << x << " " << y << " " << z;
        if (c == 255) {
          ASSERT_EQ(got, threatValue);
        }
        if (c == 0) {
          ASSERT_EQ(got, bagValue);
        }
      }
}

TEST(Composite, AHandMadeProjectionInEveryVoxelType) {
  expectHandMade<std::uint8_t>(VoxelType::kUint8, 10.f, 200.f);
  expectHandMade<std::uint16_t>(VoxelType::kUint16, 500.f, 33000.f);
  expectHandMade<float>(VoxelType::kFloat32, -1000.f, 1965.5f);
}

TEST(Composite, IntegerBagsRoundAndClampTheThreatsValues) {
  Volume bag(VoxelType::kUint8, {12, 12, 12}, {1, 1, 1});
  Projection p = handMade(bag, 300.7f);
  EXPECT_EQ(projectionIntegerValues(p)[0], 255u);
  p.values[0] = 17.5f;
  EXPECT_EQ(projectionIntegerValues(p)[0], 18u);
  p.values[0] = -4.f;
  EXPECT_EQ(projectionIntegerValues(p)[0], 0u);
}

TEST(Composite, AnyThreadCountGivesTheSameBytes) {
  const Volume bag = test::shelfBag(100, 3.f, true);
  const MaterialCalibration c = *calibrationFromProvenance(bag);
  const Projection p = projectThreat(bag, c, *findThreat("handgun"), 9);
  const Volume one = compositeThreat(bag, p, 1), three = compositeThreat(bag, p, 3);
  ASSERT_EQ(one.bytes().size(), three.bytes().size());
  EXPECT_EQ(std::memcmp(one.bytes().data(), three.bytes().data(), one.bytes().size()), 0);
  Volume inPlace = bag;
  compositeThreatInPlace(inPlace, p, 2);
  EXPECT_EQ(std::memcmp(one.bytes().data(), inPlace.bytes().data(), one.bytes().size()), 0);
}

TEST(Composite, AProjectionForAnotherBagIsRefused) {
  const Volume bag(VoxelType::kUint16, {12, 12, 12}, {1, 1, 1});
  Projection p = handMade(bag, 1000.f);
  const Volume other(VoxelType::kUint16, {12, 12, 13}, {1, 1, 1});
  EXPECT_THROW(compositeThreat(other, p), TipError);
  const Volume otherType(VoxelType::kFloat32, {12, 12, 12}, {1, 1, 1});
  EXPECT_THROW(compositeThreat(otherType, p), TipError);
  Projection outside = p;
  outside.originVoxel = {10, 5, 6};  // 10 + 3 > 12
  EXPECT_THROW(compositeThreat(bag, outside), TipError);
  Projection shortArrays = p;
  shortArrays.values.pop_back();
  EXPECT_THROW(compositeThreat(bag, shortArrays), TipError);
}

}  // namespace
}  // namespace unveil
