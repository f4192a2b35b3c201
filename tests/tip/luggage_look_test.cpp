// How a luggage scan first shows: the screening palette lands on each material's band in any calibration (the
// packer's scale gives back the baggage preset), the box of what a scan holds, and a camera that fills the frame
// with a box from any aspect.
#include <gtest/gtest.h>

#include <cmath>

#include "render/core/camera.h"
#include "render/demo/bag_painter.h"
#include "render/pack/pack_spec.h"
#include "render/tip/luggage_look.h"
#include "render/view/transfer_function_points.h"
#include "tests/tip/tip_test_util.h"

namespace unveil {
namespace {

// The colour and opacity at normalised `value`, as the renderer interpolates the points.
Vec4f sample(const TransferFunction& tf, float value) {
  const auto& p = tf.points;
  if (value <= p.front().value) return p.front().rgba;
  for (std::size_t i = 1; i < p.size(); ++i) {
    if (value <= p[i].value) {
      const float t = (value - p[i - 1].value) / (p[i].value - p[i - 1].value);
      const Vec4f a = p[i - 1].rgba, b = p[i].rgba;
      return {a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, a.z + (b.z - a.z) * t, a.w + (b.w - a.w) * t};
    }
  }
  return p.back().rgba;
}

enum class Band { kClear, kOrganic, kInorganic, kMetal };

// Which band a colour is in: clear, orange (red leads), green (green leads), blue (blue leads).
Band bandOf(Vec4f c) {
  if (c.w < 1e-4f) return Band::kClear;
  if (c.x >= c.y && c.x >= c.z) return Band::kOrganic;
  if (c.y >= c.z) return Band::kInorganic;
  return Band::kMetal;
}

void expectRising(const TransferFunction& tf) {
  ASSERT_GE(tf.points.size(), 2u);
  for (std::size_t i = 0; i < tf.points.size(); ++i) {
    EXPECT_GE(tf.points[i].value, 0.f);
    EXPECT_LE(tf.points[i].value, 1.f);
    if (i > 0) {
      EXPECT_GE(tf.points[i].value - tf.points[i - 1].value, kLuggagePointGap * 0.999f) << "point " << i;
    }
  }
}

void expectBands(const MaterialCalibration& c, const TransferFunction& tf, float lo, float hi) {
  const auto at = [&](Material m) { return sample(tf, (std::clamp(c.value(m), lo, hi) - lo) / (hi - lo)); };
  EXPECT_EQ(bandOf(at(Material::kAir)), Band::kClear);
  EXPECT_EQ(bandOf(at(Material::kLiquid)), Band::kOrganic);
  EXPECT_LT(at(Material::kLiquid).w, 0.05f) << "liquids stay see-through";
  EXPECT_EQ(bandOf(at(Material::kOrganic)), Band::kOrganic);
  EXPECT_EQ(bandOf(at(Material::kGlass)), Band::kInorganic);
  EXPECT_EQ(bandOf(at(Material::kAluminium)), Band::kInorganic);
  EXPECT_GT(at(Material::kAluminium).w, 0.5f);
  EXPECT_EQ(bandOf(at(Material::kSteel)), Band::kMetal);
  EXPECT_GE(at(Material::kSteel).w, 0.9f);
}

TEST(LuggagePalette, OnThePackersScaleItIsTheBaggagePreset) {
  const MaterialCalibration pack = packScaleCalibration("pack", kBagValueScale, namedMaterials());
  const TransferFunction tf = luggageTransferFunction(pack, 0.f, kBagValueScale);
  const TransferFunction baggage = transferFunctionPreset("baggage");
  expectRising(tf);
  ASSERT_EQ(tf.points.size(), baggage.points.size());
  // The preset was tuned by hand on this scale; the palette's points come from the materials within 0.021 of it,
  // and the same colours at each.
  for (std::size_t i = 0; i + 1 < tf.points.size(); ++i) {
    EXPECT_NEAR(tf.points[i].value, baggage.points[i].value, 0.021f) << "point " << i;
    EXPECT_EQ(bandOf(tf.points[i].rgba), bandOf(baggage.points[i].rgba)) << "point " << i;
  }
  EXPECT_EQ(sample(tf, 1.f).w, sample(baggage, 1.f).w);
  expectBands(pack, tf, 0.f, kBagValueScale);
}

TEST(LuggagePalette, HounsfieldUnitsPutEachMaterialInItsBand) {
  // A 12-bit CT: -1024 to 3071 HU, steel saturating at the top.
  const MaterialCalibration ct = hounsfieldCalibration("ct", -1024.f, 3071.f);
  const TransferFunction tf = luggageTransferFunction(ct, -1024.f, 3071.f);
  expectRising(tf);
  expectBands(ct, tf, -1024.f, 3071.f);
  // Water (0 HU) lies a quarter of the way up this range: the baggage preset's own place for it would be 0.30.
  EXPECT_NEAR(sample(tf, 1024.f / 4095.f).w, 0.03f, 0.002f);
  // A scan whose values reach only 2000 HU: the metal band still lies within its range.
  const TransferFunction narrow = luggageTransferFunction(ct, -1024.f, 2000.f);
  expectRising(narrow);
  EXPECT_EQ(bandOf(sample(narrow, 1.f)), Band::kMetal);
}

TEST(LuggagePalette, ACalibrationThatCrowdsItsMaterialsStillGivesRisingPoints) {
  // Everything above liquid saturates at one value: the later points are moved up by the gap, or dropped past 1.
  const MaterialCalibration crowded("crowded", {{Material::kAir, 0.f}, {Material::kLiquid, 100.f}, {Material::kSteel, 101.f}},
                                    0.f, 101.f);
  const TransferFunction tf = luggageTransferFunction(crowded, 0.f, 101.f);
  expectRising(tf);
  EXPECT_LE(tf.points.back().value, 1.f);
  EXPECT_EQ(bandOf(sample(tf, 0.f)), Band::kClear);
}

TEST(LuggageLook, ComesFromTheScansCalibrationOrTheProfile) {
  Volume ct(VoxelType::kFloat32, {4, 4, 4}, {1, 1, 1});
  ct.provenance.format = "dicos";
  ct.provenance.metadata = {{"Modality", "CT"}, {"RescaleSlope", "1"}, {"RescaleIntercept", "-1024"},
                            {"BitsStored", "12"}, {"PixelRepresentation", "0"}};
  ct.setValueRange(-1024.f, 3071.f);
  const auto hu = luggageLook(ct);
  ASSERT_TRUE(hu);
  EXPECT_EQ(hu->kind, CalibrationKind::kHounsfield);
  EXPECT_STREQ(calibrationKindName(hu->kind), "hounsfield");
  EXPECT_EQ(hu->materialValues[static_cast<std::size_t>(Material::kAir)], -1000.f);
  EXPECT_NEAR(hu->occupiedValue, (0.5f * (-1000.f + hu->materialValues[1]) + 1024.f) / 4095.f, 1e-5f);

  const Volume packed = test::packScaleVolume({8, 8, 8}, 1.f);
  const auto pack = luggageLook(packed);
  ASSERT_TRUE(pack);
  EXPECT_EQ(pack->kind, CalibrationKind::kPackScale);

  // A plain scan says nothing of its values: no look, unless a profile gives them.
  Volume plain(VoxelType::kUint16, {4, 4, 4}, {1, 1, 1});
  plain.provenance.format = "nrrd";
  plain.setValueRange(0.f, 40000.f);
  EXPECT_FALSE(luggageLook(plain));
  const MaterialScale profile = parseMaterialScale("air=0,organic=2400,water=1500,aluminium=9000,steel=40000");
  const auto profiled = luggageLook(plain, profile);
  ASSERT_TRUE(profiled);
  EXPECT_EQ(profiled->kind, CalibrationKind::kProfile);
  EXPECT_EQ(profiled->materialValues[static_cast<std::size_t>(Material::kSteel)], 40000.f);
  expectRising(profiled->transferFunction);
  // The scan's own calibration wins over the profile.
  EXPECT_EQ(luggageLook(packed, profile)->kind, CalibrationKind::kPackScale);
  // A profile beyond what the volume's type holds gives none.
  Volume bytes(VoxelType::kUint8, {4, 4, 4}, {1, 1, 1});
  bytes.provenance.format = "nrrd";
  EXPECT_FALSE(luggageLook(bytes, profile));
}

TEST(OccupiedBox, IsTheBricksThatHoldSomething) {
  Volume v(VoxelType::kUint8, {40, 32, 24}, {2.f, 1.f, 0.5f});
  v.setValueRange(0.f, 255.f);
  EXPECT_FALSE(occupiedBox(v, computeBrickRanges(v), 0.1f)) << "an empty scan holds nothing";
  // A block over voxels x 11..20, y 3..4, z 19..23 (up to the last z voxel). Bricks of 8 voxels take 2 voxels of
  // their neighbours into their ranges: x bricks 1 and 2 (brick 0 reaches voxel 9), y brick 0, z brick 2.
  for (int z = 19; z < 24; ++z) {
    for (int y = 3; y < 5; ++y) {
      for (int x = 11; x < 21; ++x) v.setRaw(x, y, z, 200.f);
    }
  }
  const BrickRanges ranges = computeBrickRanges(v);
  const auto box = occupiedBox(v, ranges, 0.5f);
  ASSERT_TRUE(box);
  // Each brick's whole extent: x from 8 * 2 mm to 24 * 2 mm, y to 8 * 1 mm; z brick 2 is the grid's last and ends
  // with it (24 * 0.5 mm).
  EXPECT_FLOAT_EQ(box->minMm.x, 16.f);
  EXPECT_FLOAT_EQ(box->maxMm.x, 48.f);
  EXPECT_FLOAT_EQ(box->minMm.y, 0.f);
  EXPECT_FLOAT_EQ(box->maxMm.y, 8.f);
  EXPECT_FLOAT_EQ(box->minMm.z, 8.f);
  EXPECT_FLOAT_EQ(box->maxMm.z, 12.f);
  EXPECT_FALSE(occupiedBox(v, ranges, 0.9f)) << "nothing reaches 0.9";
}

// The largest |NDC| of the box's corners as the camera sees them (1: on the frame's edge).
float largestNdc(const BoxMm& box, const CameraSettings& c, int width, int height) {
  const CameraFrame f = makeCameraFrame(c.eye, c.center, c.up, c.fovYDegrees, width, height);
  float largest = 0.f;
  for (int i = 0; i < 8; ++i) {
    const Vec3f p{i & 1 ? box.maxMm.x : box.minMm.x, i & 2 ? box.maxMm.y : box.minMm.y, i & 4 ? box.maxMm.z : box.minMm.z};
    const Vec3f v = p - f.eye;
    const float z = dot(v, f.forward);
    EXPECT_GT(z, 0.f) << "corner " << i << " behind the camera";
    largest = std::max({largest, std::fabs(dot(v, f.right) / (z * f.tanHalfFovY * f.aspect)),
                        std::fabs(dot(v, f.up) / (z * f.tanHalfFovY))});
  }
  return largest;
}

TEST(FramingCamera, FillsTheFrameWithTheBoxAtAnyAspect) {
  const BoxMm box{{100.f, 40.f, 10.f}, {700.f, 440.f, 260.f}};  // a suitcase lying in a larger scan
  const Vec3f direction{0.4f, -1.f, 0.5f};
  for (const auto& [width, height] : {std::pair{1280, 720}, std::pair{600, 800}, std::pair{720, 420}}) {
    const CameraSettings c =
        framingCamera(box, direction, {0, 0, 1}, 40.f, static_cast<float>(width) / static_cast<float>(height));
    EXPECT_NEAR(c.center.x, 400.f, 1e-3f);
    EXPECT_NEAR(c.center.y, 240.f, 1e-3f);
    EXPECT_NEAR(c.center.z, 135.f, 1e-3f);
    EXPECT_NEAR(dot(normalize(c.eye - c.center), normalize(direction)), 1.f, 1e-5f);
    // Every corner inside, and the nearest to an edge at the margin: nearer would cut the box, farther wastes frame.
    const float ndc = largestNdc(box, c, width, height);
    EXPECT_NEAR(ndc, 1.f / (1.f + kFramingMargin), 1e-3f) << width << "x" << height;
  }
}

}  // namespace
}  // namespace unveil
