// Band renders (the rows of a frame, bit for bit as in the whole frame) and stopping a render: cancelled from
// another thread, at a deadline, and the backend's next frame unharmed; on the CPU backend.
#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <thread>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/work_estimate.h"
#include "render_test_util.h"
#include "tests/common/bounded_frames.h"
#include "tests/common/watchdog.h"

namespace unveil {
namespace {

using test::finishesInTime;

const LoadedVolume& bag() {
  static const LoadedVolume volume("demo", makeDemoBag(96));
  return volume;
}

// A frame that takes the CPU backend seconds: nothing skipped, nothing terminated early, a fine step.
RenderView slowView() {
  RenderView view = test::tipLensView(640, 480);
  view.transferFunction = test::constantTransferFunction(Vec4f{0.8f, 0.7f, 0.6f, 0.0005f});
  view.emptySpaceSkipping = false;
  view.shading.enabled = 1;
  view.stepVoxels = 0.1f;
  return view;
}

void expectRowsEqual(const ImageRgba8& a, const ImageRgba8& b, int y0, int y1, const std::string& what) {
  ASSERT_EQ(a.width, b.width);
  for (int y = y0; y < y1; ++y) {
    ASSERT_EQ(std::memcmp(a.at(0, y), b.at(0, y), static_cast<std::size_t>(a.width) * 4), 0) << what << ", row " << y;
  }
}

TEST(RowBands, BandsMakeTheWholeFrameBitForBit) {
  const auto cpu = makeCpuBackend(0);
  for (bool skipping : {true, false}) {
    RenderView view = test::tipLensView(150, 101);  // rows not a multiple of the tile size
    view.emptySpaceSkipping = skipping;
    const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
    ImageRgba8 whole;
    const RenderStats wholeStats = cpu->render(bag(), frame, whole);
    // Bands cutting tiles anywhere, an empty one among them.
    const int cuts[] = {0, 7, 7, 23, 48, 49, 64, 100, 101};
    ImageRgba8 banded(150, 101);
    RenderStats sum;
    for (std::size_t i = 0; i + 1 < std::size(cuts); ++i) {
      const RowBand band{cuts[i], cuts[i + 1]};
      const RenderStats stats = cpu->renderRows(bag(), frame, band, banded, RenderControl::none());
      EXPECT_EQ(stats.pixels, static_cast<std::uint64_t>(150) * band.rows());
      EXPECT_LE(stats.samples, estimateRenderWork(frame, bag().volume, band).samples);
      sum += stats;
    }
    expectRowsEqual(whole, banded, 0, 101, skipping ? "skipping" : "no skipping");
    EXPECT_EQ(sum.samples, wholeStats.samples);
    EXPECT_EQ(sum.gradients, wholeStats.gradients);
    EXPECT_EQ(sum.pixels, wholeStats.pixels);
  }
}

TEST(RowBands, ABandLeavesTheOtherRowsAlone) {
  const auto cpu = makeCpuBackend(0);
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(80, 60));
  ImageRgba8 image(80, 60);
  std::fill(image.pixels.begin(), image.pixels.end(), std::uint8_t{77});
  cpu->renderRows(bag(), frame, RowBand{20, 30}, image, RenderControl::none());
  ImageRgba8 whole;
  cpu->render(bag(), frame, whole);
  expectRowsEqual(whole, image, 20, 30, "the band");
  for (int y : {0, 19, 30, 59}) {
    for (int x = 0; x < 80; ++x) ASSERT_EQ(image.at(x, y)[0], 77) << x << "," << y;
  }
  // An image of another size is resized to the frame first.
  ImageRgba8 small(10, 10);
  cpu->renderRows(bag(), frame, RowBand{0, 5}, small, RenderControl::none());
  EXPECT_EQ(small.width, 80);
  EXPECT_EQ(small.height, 60);
}

TEST(RowBands, RowsOutsideTheFrameAreRefused) {
  const auto cpu = makeCpuBackend(0);
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(40, 30));
  ImageRgba8 image;
  for (const RowBand band : {RowBand{-1, 5}, RowBand{5, 4}, RowBand{0, 31}, RowBand{31, RowBand::kToLastRow}}) {
    EXPECT_THROW(cpu->renderRows(bag(), frame, band, image, RenderControl::none()), std::invalid_argument)
        << band.y0 << ".." << band.y1;
  }
}

TEST(RowBands, SplitByWorkCoversTheRowsWithinTheBound) {
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(200, 150));
  const RenderWork whole = estimateRenderWork(frame, bag().volume);
  const std::vector<std::uint64_t> rows = rowSampleBounds(frame, bag().volume);
  ASSERT_EQ(rows.size(), 150u);
  std::uint64_t sum = 0;
  for (std::uint64_t r : rows) sum += r;
  EXPECT_GE(sum, whole.samples);
  EXPECT_LE(sum, whole.samples + rows.size());  // each row rounded up on its own
  for (int multiple : {1, 8}) {
    const std::uint64_t limit = whole.samples / 7;
    const std::vector<RowBand> bands = splitRowsByWork(frame, bag().volume, RowBand{3, 150}, limit, multiple);
    ASSERT_FALSE(bands.empty());
    EXPECT_EQ(bands.front().y0, 3);
    EXPECT_EQ(bands.back().y1, 150);
    const std::uint64_t banded = estimateRenderWork(frame, bag().volume, RowBand{3, 150}).samples;
    EXPECT_GE(bands.size(), (banded + limit - 1) / limit);
    for (std::size_t i = 0; i < bands.size(); ++i) {
      if (i > 0) {
        EXPECT_EQ(bands[i].y0, bands[i - 1].y1);
      }
      if (i + 1 < bands.size()) {
        EXPECT_EQ((bands[i].y1 - 3) % multiple, 0);
      }
      const std::uint64_t bound = estimateRenderWork(frame, bag().volume, bands[i]).samples;
      if (bands[i].rows() > multiple) {
        EXPECT_LE(bound, limit) << i;
      }
    }
  }
  EXPECT_EQ(splitRowsByWork(frame, bag().volume, RowBand{}, ~0ull).size(), 1u);
}

TEST(RenderStopping, CancelledBeforeItStartsRendersNothing) {
  const auto cpu = makeCpuBackend(0);
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(96, 64));
  RenderControl control;
  control.cancel();
  ImageRgba8 image;
  try {
    cpu->render(bag(), frame, image, control);
    ADD_FAILURE() << "a cancelled render returned";
  } catch (const RenderCancelled& e) {
    EXPECT_EQ(e.reason(), RenderStop::kCancelled);
    EXPECT_EQ(e.done().pixels, 0u);
    EXPECT_EQ(e.done().samples, 0u);
  }
  // Encoding paths stop too, before encoding anything.
  JpegEncoder encoder;
  EXPECT_THROW(cpu->renderJpeg(bag(), frame, JpegSettings{}, encoder, image, control), RenderCancelled);
  EXPECT_THROW(renderEncoded(*cpu, bag(), frame, ImageFormat::kPng, JpegSettings{}, encoder, image, control),
               RenderCancelled);
}

TEST(RenderStopping, APassedDeadlineStopsIt) {
  const auto cpu = makeCpuBackend(0);
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(96, 64));
  RenderControl control;
  control.deadline = std::chrono::steady_clock::now() - std::chrono::milliseconds(1);
  ImageRgba8 image;
  try {
    cpu->render(bag(), frame, image, control);
    ADD_FAILURE() << "a render past its deadline returned";
  } catch (const RenderCancelled& e) {
    EXPECT_EQ(e.reason(), RenderStop::kDeadline);
    EXPECT_EQ(e.done().pixels, 0u);
  }
  // A deadline far ahead changes nothing.
  control.deadline = std::chrono::steady_clock::now() + std::chrono::hours(1);
  ImageRgba8 plain;
  cpu->render(bag(), frame, image, control);
  cpu->render(bag(), frame, plain);
  EXPECT_EQ(image.pixels, plain.pixels);
}

// The tiles already begun finish; the rest are not started. The frame takes the CPU seconds in full, so a cancel
// after a few milliseconds lands mid-render; a backend that ignored it would render every pixel.
TEST(RenderStopping, CancelFromAnotherThreadStopsMidRender) {
  const auto cpu = makeCpuBackend(2);
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, slowView());
  const std::uint64_t all = 640ull * 480ull;
  RenderControl control;
  std::thread canceller([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    control.cancel();
  });
  ImageRgba8 image;
  const RenderStop stopped = finishesInTime("a cancelled render", [&] {
    try {
      cpu->render(bag(), frame, image, control);
    } catch (const RenderCancelled& e) {
      EXPECT_LT(e.done().pixels, all / 2);
      EXPECT_LT(e.done().samples, estimateRenderWork(frame, bag().volume).samples / 2);
      return e.reason();
    }
    return RenderStop::kNone;
  });
  canceller.join();
  EXPECT_EQ(stopped, RenderStop::kCancelled);
}

TEST(RenderStopping, ADeadlineStopsItMidRender) {
  const auto cpu = makeCpuBackend(2);
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, slowView());
  RenderControl control;
  control.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(30);
  ImageRgba8 image;
  const RenderStop stopped = finishesInTime("a render with a deadline", [&] {
    try {
      cpu->render(bag(), frame, image, control);
    } catch (const RenderCancelled& e) {
      EXPECT_LT(e.done().pixels, 640ull * 480ull / 2);
      return e.reason();
    }
    return RenderStop::kNone;
  });
  EXPECT_EQ(stopped, RenderStop::kDeadline);
}

TEST(RenderStopping, TheNextFrameIsRenderedInFull) {
  const auto cpu = makeCpuBackend(2);
  const PreparedFrame slow = prepareFrame(bag().volume, &bag().ranges, slowView());
  RenderControl control;
  control.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(10);
  ImageRgba8 image;
  EXPECT_THROW(finishesInTime("a render with a deadline", [&] { return cpu->render(bag(), slow, image, control); }),
               RenderCancelled);
  const PreparedFrame next = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(120, 90));
  const RenderStats stats = cpu->render(bag(), next, image);
  ImageRgba8 fresh;
  const RenderStats freshStats = makeCpuBackend(2)->render(bag(), next, fresh);
  EXPECT_EQ(image.pixels, fresh.pixels);
  EXPECT_EQ(stats.samples, freshStats.samples);
  EXPECT_EQ(stats.pixels, 120u * 90u);
}

}  // namespace
}  // namespace unveil
