// The one frame path: a session's lens is resolved once per change and its frames are rendered with it as it is;
// a session frame's header describes its image; REST-style views with automatic lens values resolve them once.
#include "session/frame_pipeline.h"

#include <gtest/gtest.h>

#include <cstring>

#include "protocol/session_messages.h"
#include "render/demo/demo_bag.h"
#include "session/lens_select.h"
#include "session/session_controller.h"
#include "session/view_conversion.h"

namespace unveil::session {
namespace {

using namespace std::chrono_literals;

class FramePipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { demo_ = std::make_shared<VolumeRecord>("demo-bag", makeDemoBag(48)); }
  static void TearDownTestSuite() { demo_.reset(); }

  FramePipelineTest()
      : controller_([](const std::string& id) { return id == "demo-bag" ? demo_ : nullptr; },
                    protocol::ProtocolLimits{}, SessionTiming{}),
        backend_(makeCpuBackend(2)),
        tools_{*backend_, jpeg_, scratch_} {}

  void send(const std::string& text) {
    controller_.enqueue(protocol::parseSessionCommandText(text, protocol::ProtocolLimits{}), now_);
  }

  // Steps at the wake times until the session is quiet, rendering every planned frame as a session would.
  // Returns how many frames were rendered.
  int settleAndRender() {
    int frames = 0;
    for (int i = 0; i < 1000; ++i) {
      const StepOutput out = controller_.step(now_);
      if (out.frame) {
        renderSessionFrame(tools_, *out.frame);
        ++frames;
      }
      if (!out.wakeAt) return frames;
      now_ = std::max(now_, *out.wakeAt);
    }
    ADD_FAILURE() << "the session never settled";
    return frames;
  }

  static inline std::shared_ptr<VolumeRecord> demo_;
  SessionController controller_;
  std::unique_ptr<RenderBackend> backend_;
  JpegEncoder jpeg_;
  ImageRgba8 scratch_;
  FrameTools tools_;
  Clock::time_point now_ = Clock::now();
};

TEST_F(FramePipelineTest, SessionFramesRenderTheResolvedLensWithoutResolvingAgain) {
  send(R"({"type": "open", "id": 1, "volume": "demo-bag", "width": 96, "height": 72})");
  settleAndRender();
  const std::uint64_t beforeSelect = lensResolveCount();
  send(R"({"type": "lens.select", "id": 2, "px": [63, 38]})");
  const StepOutput picked = controller_.step(now_);
  ASSERT_TRUE(picked.frame.has_value());
  ASSERT_TRUE(picked.frame->view.lens.has_value());
  EXPECT_TRUE(lensIsExplicit(*picked.frame->view.lens)) << "a planned frame carries every automatic value";
  EXPECT_EQ(lensResolveCount(), beforeSelect + 1) << "opening the lens resolves it once";

  // The opening animation renders many frames of the same lens: none resolves it again.
  renderSessionFrame(tools_, *picked.frame);
  const int animationFrames = settleAndRender();
  EXPECT_GE(animationFrames, 5);
  EXPECT_EQ(lensResolveCount(), beforeSelect + 1);

  // Orbiting changes the axis: the lens is resolved at most once per frame, and some frames reuse the last values
  // (the resolve interval), so that the search does not run on every frame.
  const std::uint64_t beforeOrbit = lensResolveCount();
  int orbitFrames = 0;
  for (int i = 0; i < 12; ++i) {
    send(R"({"type": "camera", "id": )" + std::to_string(10 + i) + R"(, "orbit": [2, 0]})");
    const StepOutput out = controller_.step(now_);
    if (out.frame) {
      renderSessionFrame(tools_, *out.frame);
      ++orbitFrames;
    }
    now_ += 40ms;
  }
  orbitFrames += settleAndRender();
  const std::uint64_t orbitResolves = lensResolveCount() - beforeOrbit;
  EXPECT_GE(orbitResolves, 1u);
  EXPECT_LT(orbitResolves, static_cast<std::uint64_t>(orbitFrames));
}

TEST_F(FramePipelineTest, SessionFrameHeaderDescribesItsImage) {
  send(R"({"type": "open", "id": 7, "volume": "demo-bag", "width": 96, "height": 72})");
  const StepOutput out = controller_.step(now_);
  ASSERT_TRUE(out.frame.has_value());
  const SessionFrame frame = renderSessionFrame(tools_, *out.frame);
  ASSERT_TRUE(frame.message);
  ASSERT_GT(frame.message->size(), protocol::FrameHeader::kBytes);
  const protocol::FrameHeader header = protocol::decodeFrameHeader(*frame.message);
  EXPECT_EQ(header.lastCommandId, 7u);
  EXPECT_EQ(header.frameId, out.frame->frameId);
  EXPECT_EQ(header.imageWidth, out.frame->view.width);
  EXPECT_EQ(header.imageHeight, out.frame->view.height);
  EXPECT_EQ(header.viewWidth, 96);
  EXPECT_EQ(header.viewHeight, 72);
  EXPECT_EQ(header.payloadBytes, frame.message->size() - protocol::FrameHeader::kBytes);
  const std::span<const std::uint8_t> payload(frame.message->data() + protocol::FrameHeader::kBytes, header.payloadBytes);
  const ImageRgba8 decoded = decodeJpeg(payload);
  EXPECT_EQ(decoded.width, out.frame->view.width);
  EXPECT_EQ(decoded.height, out.frame->view.height);
}

TEST_F(FramePipelineTest, AutomaticLensValuesAreResolvedOnceAndGiveTheImageOfTheResolvedLens) {
  const LoadedVolume& volume = demo_->loaded;
  RenderView view = defaultView(volume.volume, 96, 72);
  const LensSelection selection = selectLens(volume.volume, &volume.ranges, view, Vec2f{63, 38}, LensSettings{});
  ASSERT_TRUE(selection.hit);
  LensSettings automatic = selection.lens->settings;
  automatic.standoffMm.reset();
  view.lens = automatic;

  const std::uint64_t before = lensResolveCount();
  const EncodedImage fromAuto = renderFrame(tools_, volume, view, ImageFormat::kPng, 90);
  EXPECT_EQ(lensResolveCount(), before + 1);
  view.lens = resolveLens(volume.volume, view).settings;
  const std::uint64_t afterExplicitResolve = lensResolveCount();
  const EncodedImage fromResolved = renderFrame(tools_, volume, view, ImageFormat::kPng, 90);
  EXPECT_EQ(lensResolveCount(), afterExplicitResolve) << "an explicit lens is rendered as it is";
  EXPECT_EQ(fromAuto.bytes, fromResolved.bytes);
  EXPECT_EQ(fromAuto.format, ImageFormat::kPng);
  EXPECT_EQ(fromAuto.encoder, "png");
}

}  // namespace
}  // namespace unveil::session
