// The CUDA backend's side of bounded rendering: the frames that once looped end (under a watchdog), the work bound
// holds for its sample counts, band renders and slices give the whole frame's pixels bit for bit, and a render
// stops between slices when cancelled or at its deadline, leaving the backend ready for the next frame.
#include <gtest/gtest.h>

#include <chrono>
#include <map>
#include <set>
#include <tuple>
#include <cstring>
#include <thread>

#include "render/backend.h"
#if defined(UNVEIL_HAVE_CUDA)
#include "render/cuda/cuda_benchmarks.h"
#include "render/cuda/cuda_launch_shape.h"
#endif
#include "render/demo/demo_bag.h"
#include "render/tile_order.h"
#include "render/work_estimate.h"
#include "tests/common/bounded_frames.h"
#include "tests/common/watchdog.h"

namespace unveil {
namespace {

using test::finishesInTime;

class GpuBounded : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!cudaBackendAvailable()) GTEST_SKIP() << "no CUDA device";
    cuda_ = makeCudaBackend(0);
  }

  static const LoadedVolume& bag() {
    static const LoadedVolume volume("demo", makeDemoBag(test::kBoundedBagSize));
    return volume;
  }

  std::unique_ptr<RenderBackend> cuda_;
};

// A frame of many slices: 8K, the finest step the protocol allows, nothing skipped or terminated early.
RenderView heavyView() {
  RenderView view = test::tipLensView(7680, 4320);
  view.transferFunction = {{{0.f, Vec4f{0.8f, 0.7f, 0.6f, 0.0005f}}, {1.f, Vec4f{0.8f, 0.7f, 0.6f, 0.0005f}}}};
  view.emptySpaceSkipping = false;
  view.shading.enabled = 1;
  view.stepVoxels = 0.05f;
  return view;
}

void expectRowsEqual(const ImageRgba8& a, const ImageRgba8& b, int y0, int y1, const std::string& what) {
  ASSERT_EQ(a.width, b.width);
  ASSERT_EQ(a.height, b.height);
  for (int y = y0; y < y1; ++y) {
    ASSERT_EQ(std::memcmp(a.at(0, y), b.at(0, y), static_cast<std::size_t>(a.width) * 4), 0) << what << ", row " << y;
  }
}

TEST_F(GpuBounded, FramesFarOutsideTheVolumeEnd) {
  for (const test::BoundedFrame& c : test::boundedFrames()) {
    for (bool skipping : {true, false}) {
      RenderView view = c.view;
      view.emptySpaceSkipping = skipping;
      const std::string what = c.name + (skipping ? " (skipping)" : "");
      const PreparedFrame frame =
          finishesInTime("preparing " + what, [&] { return prepareFrame(bag().volume, &bag().ranges, view); });
      ImageRgba8 image;
      const RenderStats stats = finishesInTime("rendering " + what, [&] { return cuda_->render(bag(), frame, image); });
      EXPECT_EQ(stats.pixels, static_cast<std::uint64_t>(view.width) * view.height) << what;
      EXPECT_LE(stats.samples, estimateRenderWork(frame, bag().volume).samples) << what;
    }
  }
}

TEST_F(GpuBounded, TheReportedRenderShowsTheLensInterior) {
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::boundedFrames().front().view);
  ImageRgba8 image;
  finishesInTime("rendering", [&] { return cuda_->render(bag(), frame, image); });
  const std::uint8_t* centre = image.at(32, 32);
  EXPECT_GT(centre[0] + centre[1] + centre[2], 0);
}

TEST_F(GpuBounded, TheWorkBoundHoldsForTheCardsCounts) {
  // The card fetches every sample (no cell distances), so its counts are the CPU's without them: closer to the
  // bound, never above it.
  for (bool lens : {false, true})
    for (bool skipping : {false, true})
      for (float step : {0.25f, 0.5f, 1.5f}) {
        RenderView view = test::tipLensView(640, 480);
        if (!lens) view.lens.reset();
        view.emptySpaceSkipping = skipping;
        view.stepVoxels = step;
        const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
        ImageRgba8 image;
        const RenderStats stats = cuda_->render(bag(), frame, image);
        const RenderWork work = estimateRenderWork(frame, bag().volume);
        EXPECT_LE(stats.samples, work.samples) << lens << skipping << step;
        std::printf("lens %d skipping %d step %.2f: bound %llu, samples %llu (%.2fx)\n", lens, skipping, step,
                    static_cast<unsigned long long>(work.samples), static_cast<unsigned long long>(stats.samples),
                    static_cast<double>(work.samples) / static_cast<double>(std::max<std::uint64_t>(stats.samples, 1)));
      }
}

TEST_F(GpuBounded, BandsGiveTheWholeFramesRows) {
  for (bool skipping : {true, false}) {
    RenderView view = test::tipLensView(333, 203);
    view.emptySpaceSkipping = skipping;
    const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
    ImageRgba8 whole;
    const RenderStats wholeStats = cuda_->render(bag(), frame, whole);
    const int cuts[] = {0, 1, 9, 9, 64, 100, 131, 202, 203};
    ImageRgba8 banded(333, 203);
    RenderStats sum;
    for (std::size_t i = 0; i + 1 < std::size(cuts); ++i) {
      sum += cuda_->renderRows(bag(), frame, RowBand{cuts[i], cuts[i + 1]}, banded, RenderControl::none());
    }
    expectRowsEqual(whole, banded, 0, 203, skipping ? "skipping" : "no skipping");
    EXPECT_EQ(sum.samples, wholeStats.samples);
    EXPECT_EQ(sum.gradients, wholeStats.gradients);
    EXPECT_EQ(sum.pixels, wholeStats.pixels);
  }
  // A band leaves the other rows alone.
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(64, 48));
  ImageRgba8 image(64, 48);
  std::fill(image.pixels.begin(), image.pixels.end(), std::uint8_t{77});
  cuda_->renderRows(bag(), frame, RowBand{10, 20}, image, RenderControl::none());
  for (int x = 0; x < 64; ++x) ASSERT_EQ(image.at(x, 9)[1], 77);
  for (int x = 0; x < 64; ++x) ASSERT_EQ(image.at(x, 20)[1], 77);
  EXPECT_THROW(cuda_->renderRows(bag(), frame, RowBand{0, 49}, image, RenderControl::none()), std::invalid_argument);
}

// The whole frame goes out in many slices; bands of other boundaries (one slice each) give the same pixels, so
// where the slices fall changes nothing.
TEST_F(GpuBounded, SlicingChangesNoPixel) {
  RenderView view = heavyView();
  view.width = 3840;
  view.height = 2160;
  view.lens->radiusPx = 600.f;
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
  const std::size_t slices =
      splitRowsByWork(frame, bag().volume, RowBand{}, kCudaSliceSampleBound, 8).size();
  ASSERT_GT(slices, 2u) << "the frame should need several slices";
  ImageRgba8 whole, banded(3840, 2160);
  const RenderStats wholeStats = finishesInTime("the sliced frame", [&] { return cuda_->render(bag(), frame, whole); });
  RenderStats sum;
  for (int y = 0; y < 2160; y += 37) {
    sum += cuda_->renderRows(bag(), frame, RowBand{y, std::min(y + 37, 2160)}, banded, RenderControl::none());
  }
  expectRowsEqual(whole, banded, 0, 2160, "sliced against banded");
  EXPECT_EQ(sum.samples, wholeStats.samples);
  std::printf("%zu slices: %.2f ms whole, %.2f ms in bands of 37 rows\n", slices, wholeStats.renderMs, sum.renderMs);
}

#if defined(UNVEIL_HAVE_CUDA)
// Blocks handed out dearest first and clear cells skipped by the CPU's distances render the same pixels and shade
// the same samples as the default kernel in row order (the same samples but where clear cells are skipped), in a
// frame of one slice with the lens, a sliced one and a band; and the block times name every tile of each slice once.
TEST_F(GpuBounded, TheOrderAndTheCellDistancesChangeNoPixel) {
  RenderView sliced = heavyView();
  sliced.width = 3840;
  sliced.height = 2160;
  sliced.lens->radiusPx = 600.f;
  struct Case {
    std::string name;
    RenderView view;
    RowBand band;
  };
  const std::vector<Case> cases{{"one slice with the lens", test::tipLensView(1280, 720), RowBand{}},
                                {"a band", test::tipLensView(1280, 720), RowBand{101, 555}},
                                {"sliced", sliced, RowBand{}}};
  for (const char* shapeName : {"16x8:6:longest", "8x8:12:longest", "16x8:6:cells", "8x8:12:cells:longest"}) {
    const CudaLaunchShape shape = parseCudaLaunchShape(shapeName);
    for (const Case& c : cases) {
      const std::string what = std::string(shapeName) + ", " + c.name;
      const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, c.view);
      const RowBand band = c.band.within(c.view.height);
      if (c.name == "sliced") {
        ASSERT_GT(splitRowsByWork(frame, bag().volume, band, kCudaSliceSampleBound, shape.blockY).size(), 1u)
            << "the frame should need several slices";
      }
      ImageRgba8 rows(c.view.width, c.view.height), other(c.view.width, c.view.height);
      setCudaLaunchShape(*cuda_, CudaLaunchShape{});
      const RenderStats a = finishesInTime(what, [&] { return cuda_->renderRows(bag(), frame, band, rows, RenderControl::none()); });
      setCudaLaunchShape(*cuda_, shape);
      recordCudaBlockTimes(*cuda_, true);
      const RenderStats b =
          finishesInTime(what, [&] { return cuda_->renderRows(bag(), frame, band, other, RenderControl::none()); });
      recordCudaBlockTimes(*cuda_, false);
      setCudaLaunchShape(*cuda_, CudaLaunchShape{});
      expectRowsEqual(rows, other, band.y0, band.y1, what);
      if (shape.cellDistances) {
        // The clear cells' samples are skipped, and only they: fewer samples where skipping is on, the same
        // shaded ones.
        if (c.view.emptySpaceSkipping) {
          EXPECT_LT(b.samples, a.samples) << what;
        } else {
          EXPECT_EQ(b.samples, a.samples) << what;
        }
        std::printf("%s: %llu samples with cell distances, %llu with bricks\n", what.c_str(),
                    static_cast<unsigned long long>(b.samples), static_cast<unsigned long long>(a.samples));
      } else {
        EXPECT_EQ(a.samples, b.samples) << what;
      }
      EXPECT_EQ(a.gradients, b.gradients) << what;
      const std::vector<CudaBlockTime> blocks = lastCudaBlockTimes(*cuda_);
      std::set<std::tuple<int, int, int>> tiles;
      int slices = 0;
      for (const CudaBlockTime& t : blocks) {
        EXPECT_LE(t.startNs, t.endNs) << what;
        tiles.insert({t.slice, t.tileX, t.tileY});
        slices = std::max(slices, t.slice + 1);
      }
      EXPECT_EQ(tiles.size(), blocks.size()) << what << ": a tile rendered twice";
      const int tilesX = (c.view.width + shape.blockX - 1) / shape.blockX;
      if (slices == 1) {
        EXPECT_EQ(blocks.size(), static_cast<std::size_t>(tilesX * ((band.rows() + shape.blockY - 1) / shape.blockY)))
            << what;
      }
      if (c.name == "sliced") {
        EXPECT_GT(slices, 1) << what << ": the frame should have gone out in several slices";
      }
    }
  }
}

// The card orders the tiles as tilesLongestFirst does on the host: every tile once, and the host's classes along the
// card's order never going back (a tile near a class boundary may round into the next one on either side: at most
// one in a hundred), within a class row order.
TEST_F(GpuBounded, TheCardOrdersTheTilesAsTheHostDoes) {
  for (const char* shapeName : {"16x8:6:longest", "8x8:12:longest"}) {
    const CudaLaunchShape shape = parseCudaLaunchShape(shapeName);
    for (const auto& [w, h, lens] : {std::tuple{1280, 720, true}, std::tuple{1920, 1080, false}, std::tuple{333, 203, true}}) {
      const std::string what = std::string(shapeName) + " " + std::to_string(w) + "x" + std::to_string(h);
      RenderView view = test::tipLensView(w, h);
      if (!lens) view.lens.reset();
      const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, view);
      ImageRgba8 image(w, h);
      setCudaLaunchShape(*cuda_, shape);
      recordCudaBlockTimes(*cuda_, true);
      cuda_->renderRows(bag(), frame, RowBand{0, h}, image, RenderControl::none());
      recordCudaBlockTimes(*cuda_, false);
      setCudaLaunchShape(*cuda_, CudaLaunchShape{});
      const std::vector<CudaBlockTime> blocks = lastCudaBlockTimes(*cuda_);
      const std::vector<std::uint32_t> host = tilesLongestFirst(frame.params, RowBand{0, h}, shape.blockX, shape.blockY);
      ASSERT_EQ(blocks.size(), host.size()) << what;
      std::vector<std::uint32_t> card;
      for (const CudaBlockTime& t : blocks) {
        ASSERT_EQ(t.slice, 0) << what;
        card.push_back(tileCode(static_cast<std::uint32_t>(t.tileX), static_cast<std::uint32_t>(t.tileY)));
      }
      EXPECT_EQ(std::set<std::uint32_t>(card.begin(), card.end()).size(), card.size()) << what << ": a tile twice";
      EXPECT_EQ(std::set<std::uint32_t>(card.begin(), card.end()), std::set<std::uint32_t>(host.begin(), host.end()))
          << what;
      // The host's class of every tile, by the host's own order (classes in order, then row order within one).
      std::map<std::uint32_t, int> hostClass;
      {
        int cls = 0;
        for (std::size_t i = 0; i < host.size(); ++i) {
          const auto rowOrder = [](std::uint32_t c) { return std::pair{c >> 16, c & 0xffffu}; };
          if (i > 0 && rowOrder(host[i]) < rowOrder(host[i - 1])) ++cls;  // a new class starts where row order breaks
          hostClass[host[i]] = cls;
        }
      }
      std::size_t same = 0, backwards = 0;
      for (std::size_t i = 0; i < card.size(); ++i) {
        same += card[i] == host[i];
        if (i > 0 && hostClass[card[i]] < hostClass[card[i - 1]]) ++backwards;
      }
      std::printf("%s: %zu of %zu tiles where the host has them, %zu steps back\n", what.c_str(), same, card.size(), backwards);
      EXPECT_LE(backwards * 100, card.size()) << what;
      EXPECT_GE(same * 10, card.size() * 9) << what;
    }
  }
}

// Without a benchmark's shape, a frame gets the one for its size: 8x8 blocks dearest first from 1920x1080 on, the
// default below; either way the default's pixels.
TEST_F(GpuBounded, EachFrameSizeGetsItsShapeAndTheDefaultsPixels) {
  for (const auto& [w, h] : {std::pair{1920, 1080}, std::pair{1280, 720}}) {
    const std::string what = std::to_string(w) + "x" + std::to_string(h);
    const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(w, h));
    ImageRgba8 reference(w, h), sized(w, h);
    setCudaLaunchShape(*cuda_, CudaLaunchShape{});
    const RenderStats a = cuda_->renderRows(bag(), frame, RowBand{0, h}, reference, RenderControl::none());
    clearCudaLaunchShape(*cuda_);
    recordCudaBlockTimes(*cuda_, true);
    const RenderStats b = cuda_->renderRows(bag(), frame, RowBand{0, h}, sized, RenderControl::none());
    recordCudaBlockTimes(*cuda_, false);
    const std::vector<CudaBlockTime> blocks = lastCudaBlockTimes(*cuda_);
    setCudaLaunchShape(*cuda_, CudaLaunchShape{});
    expectRowsEqual(reference, sized, 0, h, what);
    EXPECT_EQ(a.samples, b.samples) << what;
    const CudaLaunchShape shape = cudaShapeForFrame(static_cast<long long>(w) * h);
    EXPECT_EQ(shape.blockX, w >= 1920 ? 8 : 16) << what;
    EXPECT_EQ(blocks.size(), static_cast<std::size_t>(((w + shape.blockX - 1) / shape.blockX) *
                                                      ((h + shape.blockY - 1) / shape.blockY)))
        << what << ": the blocks of the frame's shape";
  }
}
#endif  // the launch shapes and block times exist only where the CUDA backend is built

TEST_F(GpuBounded, ACancelledRenderLaunchesNothing) {
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(320, 240));
  RenderControl control;
  control.cancel();
  ImageRgba8 image;
  try {
    cuda_->render(bag(), frame, image, control);
    ADD_FAILURE() << "a cancelled render returned";
  } catch (const RenderCancelled& e) {
    EXPECT_EQ(e.reason(), RenderStop::kCancelled);
    EXPECT_EQ(e.done().pixels, 0u);
    EXPECT_EQ(e.done().samples, 0u);
  }
  JpegEncoder encoder;
  EXPECT_THROW(cuda_->renderJpeg(bag(), frame, JpegSettings{}, encoder, image, control), RenderCancelled);
  RenderControl late;
  late.deadline = std::chrono::steady_clock::now() - std::chrono::milliseconds(1);
  try {
    cuda_->render(bag(), frame, image, late);
    ADD_FAILURE() << "a render past its deadline returned";
  } catch (const RenderCancelled& e) {
    EXPECT_EQ(e.reason(), RenderStop::kDeadline);
  }
}

TEST_F(GpuBounded, ADeadlineStopsAHeavyFrameBetweenSlices) {
  const PreparedFrame frame = prepareFrame(bag().volume, &bag().ranges, heavyView());
  ASSERT_GT(splitRowsByWork(frame, bag().volume, RowBand{}, kCudaSliceSampleBound, 8).size(), 10u);
  RenderControl control;
  control.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(3);
  ImageRgba8 image;
  const RenderStop stopped = finishesInTime("a heavy render with a deadline", [&] {
    try {
      cuda_->render(bag(), frame, image, control);
    } catch (const RenderCancelled& e) {
      EXPECT_LT(e.done().pixels, 7680ull * 4320ull / 2);
      return e.reason();
    }
    return RenderStop::kNone;
  });
  EXPECT_EQ(stopped, RenderStop::kDeadline);
}

TEST_F(GpuBounded, ACancelFromAnotherThreadStopsItAndTheNextFrameIsWhole) {
  const PreparedFrame heavy = prepareFrame(bag().volume, &bag().ranges, heavyView());
  for (bool jpeg : {false, true}) {
    RenderControl control;
    std::thread canceller([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(3));
      control.cancel();
    });
    ImageRgba8 image;
    JpegEncoder encoder;
    const RenderStop stopped = finishesInTime("a cancelled heavy render", [&] {
      try {
        if (jpeg) {
          cuda_->renderJpeg(bag(), heavy, JpegSettings{}, encoder, image, control);
        } else {
          cuda_->render(bag(), heavy, image, control);
        }
      } catch (const RenderCancelled& e) {
        EXPECT_LT(e.done().pixels, 7680ull * 4320ull / 2);
        return e.reason();
      }
      return RenderStop::kNone;
    });
    canceller.join();
    EXPECT_EQ(stopped, RenderStop::kCancelled) << (jpeg ? "jpeg" : "rgba");
  }
  // The backend renders the next frame as a fresh one does.
  const PreparedFrame next = prepareFrame(bag().volume, &bag().ranges, test::tipLensView(640, 480));
  ImageRgba8 image, fresh;
  const RenderStats stats = cuda_->render(bag(), next, image);
  const RenderStats freshStats = makeCudaBackend(0)->render(bag(), next, fresh);
  EXPECT_EQ(image.pixels, fresh.pixels);
  EXPECT_EQ(stats.samples, freshStats.samples);
  JpegEncoder encoder;
  ImageRgba8 scratch;
  const EncodedImage encoded = cuda_->renderJpeg(bag(), next, JpegSettings{}, encoder, scratch);
  EXPECT_EQ(decodeJpeg(encoded.bytes).width, 640);
}

}  // namespace
}  // namespace unveil
