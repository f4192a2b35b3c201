// Session logic without sockets or a renderer: coalescing, adaptive quality, the lens animation and its pacing,
// errors that leave the session usable, and volume removal.
#include "session/session_controller.h"

#include <gtest/gtest.h>

#include <cmath>

#include "protocol/json_guard.h"
#include "render/demo/demo_bag.h"

namespace unveil::session {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using protocol::FrameHeader;

class SessionControllerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { demo_ = std::make_shared<VolumeRecord>("demo-bag", makeDemoBag(48)); }
  static void TearDownTestSuite() { demo_.reset(); }

  SessionControllerTest()
      : controller_([](const std::string& id) { return id == "demo-bag" ? demo_ : nullptr; },
                    protocol::ProtocolLimits{}, timing()) {}

  static SessionTiming timing() {
    SessionTiming t;
    t.lensOpenDuration = 800ms;
    t.stillDelay = 150ms;
    t.maxAnimationFps = 60;
    return t;
  }

  void send(const std::string& text) {
    controller_.enqueue(protocol::parseSessionCommandText(text, protocol::ProtocolLimits{}), now_);
  }

  StepOutput step(Clock::duration advance = 0ms) {
    now_ += advance;
    return controller_.step(now_);
  }

  static std::vector<json> replies(const StepOutput& out) {
    std::vector<json> result;
    for (const auto& r : out.replies) result.push_back(json::parse(r));
    return result;
  }

  void openDemo(int width = 96, int height = 72) {
    send(R"({"type": "open", "id": 1, "volume": "demo-bag", "width": )" + std::to_string(width) +
         R"(, "height": )" + std::to_string(height) + "}");
    const StepOutput out = step();
    ASSERT_TRUE(out.frame.has_value());
    ASSERT_TRUE(out.state.has_value());
    settle();
  }

  // Runs steps at their wake times until nothing more is due; returns the frames planned.
  std::vector<FramePlan> settle(int maxSteps = 1000) {
    std::vector<FramePlan> frames;
    for (int i = 0; i < maxSteps; ++i) {
      StepOutput out = controller_.step(now_);
      if (out.frame) frames.push_back(*out.frame);
      for (auto& r : out.replies) settleReplies_.push_back(json::parse(r));
      if (!out.wakeAt) return frames;
      now_ = std::max(now_, *out.wakeAt);
    }
    ADD_FAILURE() << "the session never settled";
    return frames;
  }

  static inline std::shared_ptr<VolumeRecord> demo_;
  SessionController controller_;
  Clock::time_point now_ = Clock::now();
  std::vector<json> settleReplies_;
};

TEST_F(SessionControllerTest, IdleSessionRendersNothing) {
  const StepOutput out = step();
  EXPECT_FALSE(out.frame.has_value());
  EXPECT_FALSE(out.wakeAt.has_value());
  EXPECT_TRUE(out.replies.empty());
}

TEST_F(SessionControllerTest, OpenRendersInteractiveThenOneStillFrame) {
  send(R"({"type": "open", "id": 1, "volume": "demo-bag", "width": 96, "height": 72})");
  const StepOutput first = step();
  ASSERT_TRUE(first.frame.has_value());
  EXPECT_TRUE(first.frame->flags & FrameHeader::kInteractive);
  EXPECT_EQ(first.frame->view.width, 48);  // interactive scale 0.5
  EXPECT_EQ(first.frame->viewWidth, 96);
  EXPECT_EQ(first.frame->jpegQuality, protocol::QualitySettings::kDefaultInteractiveJpegQuality);
  EXPECT_EQ(first.frame->lastCommandId, 1u);
  const json state = json::parse(*first.state);
  EXPECT_EQ(state["type"], "state");
  EXPECT_EQ(state["volume"], "demo-bag");
  ASSERT_TRUE(first.wakeAt.has_value());
  EXPECT_EQ(*first.wakeAt, now_ + 150ms);

  EXPECT_FALSE(step(100ms).frame.has_value());  // input has not settled yet
  const StepOutput still = step(50ms);
  ASSERT_TRUE(still.frame.has_value());
  EXPECT_TRUE(still.frame->flags & FrameHeader::kStill);
  EXPECT_EQ(still.frame->view.width, 96);
  EXPECT_EQ(still.frame->jpegQuality, protocol::QualitySettings::kDefaultStillJpegQuality);
  EXPECT_FALSE(still.wakeAt.has_value());
  EXPECT_FALSE(step(1s).frame.has_value());
}

TEST_F(SessionControllerTest, CoalescesQueuedCommandsIntoOneFrame) {
  openDemo();
  for (int id = 2; id <= 11; ++id) {
    send(R"({"type": "camera", "id": )" + std::to_string(id) + R"(, "orbit": [3, 1]})");
  }
  const StepOutput out = step();
  ASSERT_TRUE(out.frame.has_value());
  EXPECT_EQ(out.frame->lastCommandId, 11u);
  EXPECT_TRUE(out.replies.empty());
  ASSERT_TRUE(out.state.has_value());
  EXPECT_EQ(json::parse(*out.state)["id"], 11);
  EXPECT_FALSE(step().frame.has_value());
}

TEST_F(SessionControllerTest, CameraMovesChangeTheView) {
  openDemo();
  send(R"({"type": "camera", "id": 2, "zoom": 2})");
  const json zoomed = json::parse(*step().state)["view"]["camera"];
  send(R"({"type": "camera", "id": 3, "orbit": [90, 0]})");
  const json orbited = json::parse(*step().state)["view"]["camera"];
  EXPECT_EQ(zoomed["center"], orbited["center"]);
  EXPECT_NE(zoomed["eye"], orbited["eye"]);
  send(R"({"type": "camera", "id": 4, "pan": [10, 0]})");
  const json panned = json::parse(*step().state)["view"]["camera"];
  EXPECT_NE(panned["center"], orbited["center"]);
  // Pitch stops short of the pole instead of flipping the camera.
  send(R"({"type": "camera", "id": 5, "orbit": [0, 500]})");
  const StepOutput out = step();
  EXPECT_TRUE(out.replies.empty());
  EXPECT_TRUE(out.frame.has_value());
}

TEST_F(SessionControllerTest, ErrorsLeaveTheSessionUsable) {
  send(R"({"type": "camera", "id": 1, "zoom": 2})");
  auto r = replies(step());
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0]["error"]["code"], "not_open");
  EXPECT_EQ(r[0]["id"], 1);

  send(R"({"type": "open", "id": 2, "volume": "nope", "width": 96, "height": 72})");
  r = replies(step());
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0]["error"]["code"], "unknown_volume");
  EXPECT_EQ(r[0]["error"]["field"], "volume");

  openDemo();
  send(R"({"type": "lens.radius", "id": 3, "deltaPx": 10})");
  send(R"({"type": "camera", "id": 4, "zoom": 1.5})");
  const StepOutput out = step();
  r = replies(out);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0]["error"]["code"], "no_lens");
  ASSERT_TRUE(out.frame.has_value());
  EXPECT_EQ(out.frame->lastCommandId, 4u);
}

TEST_F(SessionControllerTest, LensSelectOpensWithAnAnimationThenSettles) {
  openDemo();
  send(R"({"type": "lens.select", "id": 2, "px": [63, 38]})");
  const StepOutput out = step();
  const auto r = replies(out);
  ASSERT_EQ(r.size(), 1u);
  ASSERT_EQ(r[0]["type"], "picked");
  ASSERT_TRUE(r[0]["hit"].get<bool>()) << r[0].dump();
  EXPECT_EQ(r[0]["lens"]["progress"], 1.0);
  EXPECT_TRUE(r[0]["lens"].contains("target"));
  EXPECT_NE(r[0]["lens"]["standoff"], "auto");  // resolved
  ASSERT_TRUE(out.frame.has_value());
  EXPECT_TRUE(out.frame->flags & FrameHeader::kLensAnimating);
  ASSERT_TRUE(out.frame->view.lens.has_value());
  EXPECT_FLOAT_EQ(out.frame->view.lens->progress, 0.f);
  // The lens centre and radius follow the reduced render size.
  EXPECT_NEAR(out.frame->view.lens->centerPx.x, 31.5f, 0.01f);

  // A step right after a frame renders nothing: at most 60 frames per second.
  EXPECT_FALSE(step(5ms).frame.has_value());

  const std::vector<FramePlan> frames = settle();
  ASSERT_GE(frames.size(), 10u);
  float previous = 0.f;
  for (std::size_t i = 0; i + 1 < frames.size(); ++i) {
    ASSERT_TRUE(frames[i].view.lens.has_value());
    EXPECT_GE(frames[i].view.lens->progress, previous);
    previous = frames[i].view.lens->progress;
  }
  // The last animation frame reaches progress 1; one full-quality frame follows, then nothing.
  EXPECT_FLOAT_EQ(frames[frames.size() - 2].view.lens->progress, 1.f);
  EXPECT_TRUE(frames.back().flags & FrameHeader::kStill);
  EXPECT_FALSE(frames.back().flags & FrameHeader::kLensAnimating);
  EXPECT_TRUE(controller_.lensOpen());
  EXPECT_FALSE(controller_.animating());
  EXPECT_LE(frames.size(), 60u);
}

TEST_F(SessionControllerTest, LensAdjustmentsAndClose) {
  openDemo();
  send(R"({"type": "lens.select", "id": 2, "px": [63, 38]})");
  step();
  settle();
  send(R"({"type": "lens.radius", "id": 3, "radiusPx": 500})");
  send(R"({"type": "lens.attraction", "id": 4, "delta": -0.25})");
  send(R"({"type": "lens.fov", "id": 5, "degrees": 90})");
  send(R"({"type": "lens.rotate", "id": 6, "dYawDegrees": 10, "dPitchDegrees": -5})");
  const StepOutput out = step();
  EXPECT_TRUE(out.replies.empty()) << out.replies[0];
  const json lens = json::parse(*out.state)["view"]["lens"];
  EXPECT_EQ(lens["radiusPx"], 36.0);  // clamped to min(96, 72) / 2
  EXPECT_EQ(lens["attraction"], 0.75);
  EXPECT_EQ(lens["yawDegrees"], 10.0);
  EXPECT_EQ(lens["pitchDegrees"], -5.0);
  EXPECT_GE(lens["fovDegrees"].get<double>(), 90.0);

  const json targetBefore = lens["target"];
  send(R"({"type": "lens.focus", "id": 7, "dxPx": 0, "dyPx": 0, "dDepthMm": 10})");
  const json focused = json::parse(*step().state)["view"]["lens"];
  EXPECT_NE(focused["target"], targetBefore);

  send(R"({"type": "lens.fov", "id": 8, "degrees": "auto"})");
  const json autoState = json::parse(*step().state);
  EXPECT_TRUE(autoState["lens"]["fovAuto"].get<bool>());
  EXPECT_TRUE(autoState["view"]["lens"]["fovDegrees"].is_number());

  send(R"({"type": "lens.close", "id": 9})");
  const StepOutput closing = step();
  ASSERT_TRUE(closing.frame.has_value());
  EXPECT_TRUE(closing.frame->flags & FrameHeader::kLensAnimating);
  settle();
  EXPECT_FALSE(controller_.lensOpen());
  send(R"({"type": "lens.close", "id": 10})");
  EXPECT_EQ(replies(step())[0]["error"]["code"], "no_lens");
}

TEST_F(SessionControllerTest, LensValuesAreRefreshedAtMostEveryIntervalAndBeforeTheStillFrame) {
  openDemo();
  send(R"({"type": "lens.select", "id": 2, "px": [63, 38]})");
  step();
  settle();
  // The first move after a while resolves at once; a second one right after it keeps those values.
  send(R"({"type": "camera", "id": 3, "orbit": [8, 0]})");
  ASSERT_TRUE(step().frame.has_value());
  send(R"({"type": "camera", "id": 4, "orbit": [8, 0]})");
  const StepOutput moved = step();
  ASSERT_TRUE(moved.frame.has_value());
  const json before = json::parse(*moved.state)["view"]["lens"];
  // Settling re-resolves before the still frame and reports the result.
  StepOutput out;
  do {
    out = step(timing().stillDelay);
  } while (!out.frame);
  EXPECT_TRUE(out.frame->flags & FrameHeader::kStill);
  ASSERT_TRUE(out.state.has_value()) << "the refreshed lens was not reported";
  const json after = json::parse(*out.state)["view"]["lens"];
  EXPECT_EQ(after["target"], before["target"]);
  EXPECT_TRUE(after["standoff"].is_number());
  EXPECT_FALSE(step(1s).frame.has_value());
}

TEST_F(SessionControllerTest, QualitySettingsApply) {
  openDemo(200, 100);
  send(R"({"type": "quality", "id": 2, "interactive": {"jpegQuality": 30, "scale": 0.25}, "still": {"jpegQuality": 99}})");
  const StepOutput out = step();
  ASSERT_TRUE(out.frame.has_value());
  EXPECT_EQ(out.frame->view.width, 50);
  EXPECT_EQ(out.frame->view.height, 25);
  EXPECT_EQ(out.frame->jpegQuality, 30);
  const auto frames = settle();
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].jpegQuality, 99);
  send(R"({"type": "resize", "id": 3, "width": 64, "height": 64})");
  const StepOutput resized = step();
  ASSERT_TRUE(resized.frame.has_value());
  EXPECT_EQ(resized.frame->viewWidth, 64);
  EXPECT_EQ(resized.frame->view.width, 16);  // never below the minimum image size
}

TEST_F(SessionControllerTest, SlowLinkPresetCheapensInteractiveFramesOnly) {
  openDemo(1280, 720);
  send(R"({"type": "quality", "id": 2, "preset": "slow-link"})");
  send(R"({"type": "camera", "id": 3, "orbit": [5, 0]})");
  const StepOutput out = step();
  ASSERT_TRUE(out.frame.has_value());
  ASSERT_TRUE(out.state.has_value());
  const protocol::QualitySettings slow = *protocol::qualityPreset("slow-link");
  EXPECT_TRUE(out.frame->flags & FrameHeader::kInteractive);
  EXPECT_EQ(out.frame->view.width, static_cast<int>(std::lround(1280 * slow.interactiveScale)));
  EXPECT_EQ(out.frame->view.height, static_cast<int>(std::lround(720 * slow.interactiveScale)));
  EXPECT_EQ(out.frame->jpegQuality, slow.interactiveJpegQuality);
  EXPECT_EQ(json::parse(*out.state)["quality"]["preset"], "slow-link");
  // Once the input stops, the still frame is full size at full's still quality.
  const auto frames = settle();
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_TRUE(frames[0].flags & FrameHeader::kStill);
  EXPECT_EQ(frames[0].view.width, 1280);
  EXPECT_EQ(frames[0].view.height, 720);
  EXPECT_EQ(frames[0].jpegQuality, protocol::QualitySettings::kDefaultStillJpegQuality);
  // "full" brings the defaults back; a field changed after it makes the settings no preset's.
  send(R"({"type": "quality", "id": 4, "preset": "full"})");
  send(R"({"type": "camera", "id": 5, "orbit": [5, 0]})");
  const StepOutput full = step();
  ASSERT_TRUE(full.frame.has_value());
  EXPECT_EQ(full.frame->view.width, 640);
  EXPECT_EQ(full.frame->jpegQuality, protocol::QualitySettings::kDefaultInteractiveJpegQuality);
  EXPECT_EQ(json::parse(*full.state)["quality"]["preset"], "full");
  settle();
  send(R"({"type": "quality", "id": 6, "interactive": {"scale": 0.75}})");
  const StepOutput custom = step();
  ASSERT_TRUE(custom.state.has_value());
  EXPECT_EQ(json::parse(*custom.state)["quality"]["preset"], "custom");
}

TEST_F(SessionControllerTest, VolumeRemovalEndsRendering) {
  openDemo();
  controller_.volumeRemoved("demo-bag");
  const StepOutput out = step();
  const auto r = replies(out);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0]["error"]["code"], "volume_removed");
  EXPECT_FALSE(out.frame.has_value());
  EXPECT_FALSE(controller_.isOpen());
  send(R"({"type": "camera", "id": 5, "zoom": 2})");
  EXPECT_EQ(replies(step())[0]["error"]["code"], "not_open");
}

}  // namespace
}  // namespace unveil::session
