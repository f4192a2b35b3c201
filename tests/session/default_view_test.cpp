// The view a volume opens with: a calibrated luggage scan gets the luggage palette at its materials and a camera that
// frames what it holds, not the grid around it; a scan without a calibration keeps ct-bone with its whole box
// framed, unless the server's profile calibrates it; the demo bag keeps its own camera; a session's open starts
// from that view.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "protocol/session_messages.h"
#include "render/core/camera.h"
#include "render/demo/bag_painter.h"
#include "render/demo/demo_bag.h"
#include "session/session_controller.h"
#include "session/view_conversion.h"

namespace unveil::session {
namespace {

using nlohmann::json;

// A packed bag in a grid of 256 mm a side: a plastic block 48 mm a side over voxels x 18..29, y 10..21, z 2..13.
std::shared_ptr<VolumeRecord> smallBagInLargeGrid() {
  Volume v(VoxelType::kUint16, {64, 64, 64}, {4.f, 4.f, 4.f});
  v.provenance.format = "pack";
  v.setValueRange(0.f, kBagValueScale);
  for (int z = 2; z < 14; ++z) {
    for (int y = 10; y < 22; ++y) {
      for (int x = 18; x < 30; ++x) v.setRaw(x, y, z, 0.33f * kBagValueScale);
    }
  }
  return std::make_shared<VolumeRecord>("bag-1", std::move(v));
}

// The largest |NDC| of the box's corners under the view's camera (1: on the frame's edge); fails for a corner behind it.
float largestNdc(const BoxMm& box, const RenderView& view) {
  const CameraSettings& c = view.camera;
  const CameraFrame f = makeCameraFrame(c.eye, c.center, c.up, c.fovYDegrees, view.width, view.height);
  float largest = 0.f;
  for (int i = 0; i < 8; ++i) {
    const Vec3f p{i & 1 ? box.maxMm.x : box.minMm.x, i & 2 ? box.maxMm.y : box.minMm.y, i & 4 ? box.maxMm.z : box.minMm.z};
    const Vec3f d = p - f.eye;
    const float z = dot(d, f.forward);
    EXPECT_GT(z, 0.f);
    largest = std::max({largest, std::fabs(dot(d, f.right) / (z * f.tanHalfFovY * f.aspect)),
                        std::fabs(dot(d, f.up) / (z * f.tanHalfFovY))});
  }
  return largest;
}

TEST(DefaultView, ACalibratedScanOpensWithTheLuggagePaletteFramingWhatItHolds) {
  const auto record = smallBagInLargeGrid();
  ASSERT_TRUE(record->luggage);
  EXPECT_EQ(record->luggage->kind, CalibrationKind::kPackScale);
  // The bricks around the block, not the grid: bricks of 8 voxels (32 mm), each range reaching 2 voxels beyond its
  // brick, hold it in x bricks 2..3, y bricks 1..2 and z bricks 0..1.
  EXPECT_EQ(record->framedBox.minMm.x, 64.f);
  EXPECT_EQ(record->framedBox.maxMm.x, 128.f);
  EXPECT_EQ(record->framedBox.minMm.y, 32.f);
  EXPECT_EQ(record->framedBox.maxMm.y, 96.f);
  EXPECT_EQ(record->framedBox.minMm.z, 0.f);
  EXPECT_EQ(record->framedBox.maxMm.z, 64.f);

  const RenderView view = defaultView(*record, 320, 200);
  EXPECT_TRUE(view.transferFunction.preset.empty()) << "points, written back as points";
  ASSERT_EQ(view.transferFunction.points.size(), record->luggage->transferFunction.points.size());
  const Vec3f center = (record->framedBox.minMm + record->framedBox.maxMm) * 0.5f;
  EXPECT_NEAR(length(view.camera.center - center), 0.f, 1e-3f);
  EXPECT_NEAR(largestNdc(record->framedBox, view), 1.f / (1.f + kFramingMargin), 1e-3f);
  // The grid's old default stood 1.9 times its diagonal away: the block was a speck.
  EXPECT_LT(length(view.camera.eye - view.camera.center), 0.5f * 1.9f * length(record->loaded.volume.extentMm()));
}

TEST(DefaultView, AScanWithoutCalibrationKeepsCtBoneAndFramesItsWholeBox) {
  Volume v(VoxelType::kUint8, {32, 24, 16}, {2.f, 2.f, 2.f});
  v.provenance.format = "nrrd";
  v.setValueRange(0.f, 255.f);
  const auto record = std::make_shared<VolumeRecord>("head", std::move(v));
  EXPECT_FALSE(record->luggage);
  EXPECT_EQ(record->framedBox.maxMm.x, 64.f);
  const RenderView view = defaultView(*record, 400, 300);
  EXPECT_EQ(view.transferFunction.preset, "ct-bone");
  EXPECT_NEAR(largestNdc(BoxMm{{0, 0, 0}, {64.f, 48.f, 32.f}}, view), 1.f / (1.f + kFramingMargin), 1e-3f);
}

TEST(DefaultView, ARegistrysProfileCalibratesScansThatCarryNone) {
  VolumeRegistry registry;
  const auto plain = [] {
    Volume v(VoxelType::kUint16, {16, 16, 16}, {2.f, 2.f, 2.f});
    v.provenance.format = "nrrd";
    v.setValueRange(0.f, 40000.f);
    v.setRaw(12, 12, 12, 9000.f);
    return v;
  };
  EXPECT_FALSE(registry.add("before", plain(), false)->luggage);
  registry.setMaterialProfile("air=0,organic=2400,water=1500,aluminium=9000,steel=40000");
  const auto profiled = registry.add("after", plain(), false);
  ASSERT_TRUE(profiled->luggage);
  EXPECT_EQ(profiled->luggage->kind, CalibrationKind::kProfile);
  // Its box is what the profile calls occupied: the one voxel of aluminium, in brick 1 (16 to 32 mm, the grid's end).
  EXPECT_EQ(profiled->framedBox.minMm.x, 16.f);
  EXPECT_EQ(profiled->framedBox.maxMm.x, 32.f);
  EXPECT_THROW(registry.setMaterialProfile("air=0"), TipError);
  registry.setMaterialProfile("");
  EXPECT_FALSE(registry.add("again", plain(), false)->luggage);
}

TEST(DefaultView, TheDemoBagKeepsItsOwnCamera) {
  const VolumeRecord demo("demo-bag", makeDemoBag(32));
  const RenderView view = defaultView(demo, 320, 240);
  EXPECT_EQ(view.transferFunction.preset, "baggage");
  EXPECT_EQ(view.camera.eye.x, demoBagDefaultCamera().eye.x);
  EXPECT_EQ(view.camera.center.z, demoBagDefaultCamera().center.z);
}

TEST(DefaultView, ASessionOpensACalibratedScanWithIt) {
  const auto record = smallBagInLargeGrid();
  SessionController controller([&](const std::string& id) { return id == "bag-1" ? record : nullptr; },
                               protocol::ProtocolLimits{}, SessionTiming{});
  const auto now = Clock::now();
  controller.enqueue(protocol::parseSessionCommandText(R"({"type": "open", "id": 1, "volume": "bag-1", "width": 320, "height": 200})",
                                                       protocol::ProtocolLimits{}),
                     now);
  const StepOutput out = controller.step(now);
  ASSERT_TRUE(out.state);
  const json state = json::parse(*out.state);
  const json& tf = state["view"]["transferFunction"];
  ASSERT_TRUE(tf.contains("points")) << tf.dump();
  EXPECT_EQ(tf["points"].size(), record->luggage->transferFunction.points.size());
  const Vec3f center = (record->framedBox.minMm + record->framedBox.maxMm) * 0.5f;
  EXPECT_NEAR(state["view"]["camera"]["center"][0].get<double>(), center.x, 1e-3);
}

}  // namespace
}  // namespace unveil::session
