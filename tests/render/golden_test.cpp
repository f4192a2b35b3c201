// Golden images, after the analytic tests: the demo bag with and without the lens against stored PNGs.
// Set UNVEIL_UPDATE_GOLDEN=1 to rewrite them (then look at them before committing).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "render/demo/demo_bag.h"
#include "render_test_util.h"

namespace unveil {
namespace {

constexpr int kGoldenMaxChannelDifference = 3;
constexpr double kGoldenMaxShareDifferent = 0.002;  // pixels differing by more than one level

void expectMatchesGolden(const std::string& name, const ImageRgba8& image) {
  const std::filesystem::path golden = std::filesystem::path(UNVEIL_SOURCE_DIR) / "tests/golden" / (name + ".png");
  if (const char* update = std::getenv("UNVEIL_UPDATE_GOLDEN"); update && std::string(update) == "1") {
    writeImageFile(golden, image);
    GTEST_SKIP() << "rewrote " << golden;
  }
  ASSERT_TRUE(std::filesystem::exists(golden)) << golden;
  const ImageRgba8 expected = readImageFile(golden);
  ASSERT_EQ(expected.width, image.width);
  ASSERT_EQ(expected.height, image.height);
  int maxDiff = 0;
  std::size_t different = 0;
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      const int d = test::maxChannelDiff(expected, image, x, y);
      maxDiff = std::max(maxDiff, d);
      if (d > 1) ++different;
    }
  const double share = static_cast<double>(different) / (image.width * image.height);
  if (maxDiff > kGoldenMaxChannelDifference || share > kGoldenMaxShareDifferent) {
    test::writeArtifact(name + "-actual", image);
    test::writeArtifact(name + "-expected", expected);
    test::writeArtifact(name + "-diff", test::diffImage(expected, image));
  }
  EXPECT_LE(maxDiff, kGoldenMaxChannelDifference) << name;
  EXPECT_LE(share, kGoldenMaxShareDifferent) << name;
}

RenderView goldenView() {
  RenderView view;
  view.width = 200;
  view.height = 150;
  view.camera = demoBagDefaultCamera();
  return view;
}

TEST(Golden, DemoBagDefaultView) { expectMatchesGolden("demo-bag-96", test::renderCpu(makeDemoBag(96), goldenView())); }

TEST(Golden, DemoBagThroughTheLens) {
  RenderView view = goldenView();
  LensSettings lens;
  const CameraFrame cam = makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up, 40.f, 200, 150);
  projectToScreen(cam, demoBagLayout().visibleTip, lens.centerPx);
  lens.radiusPx = 45.f;
  lens.target = demoBagLayout().visibleTip;
  lens.standoffMm = 40.f;
  lens.yawDegrees = -14.f;
  view.lens = lens;
  expectMatchesGolden("demo-bag-96-lens", test::renderCpu(makeDemoBag(96), view));
}

}  // namespace
}  // namespace unveil
