// Transfer functions: baking control points, presets, range queries used by empty-space skipping.
#include <gtest/gtest.h>

#include <stdexcept>

#include "render/transfer_function.h"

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

}  // namespace
}  // namespace unveil
