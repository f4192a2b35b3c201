// The backend-neutral JPEG path: without a GPU encoder it renders and encodes with TurboJPEG.
#include <gtest/gtest.h>

#include "render/backend.h"
#include "render/demo/demo_bag.h"

namespace unveil {
namespace {

TEST(BackendJpeg, CpuBackendFallsBackToTurboJpeg) {
  auto cpu = makeCpuBackend(2);
  const LoadedVolume bag("demo", makeDemoBag(48));
  RenderView view;
  view.width = 160;
  view.height = 120;
  view.camera = demoBagDefaultCamera();
  const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, view);
  JpegEncoder encoder;
  ImageRgba8 scratch;
  JpegSettings settings;
  settings.quality = 90;
  const EncodedImage out = cpu->renderJpeg(bag, frame, settings, encoder, scratch);
  EXPECT_EQ(out.encoder, "turbojpeg");
  EXPECT_EQ(cpu->jpegEncoderName(), "turbojpeg");
  EXPECT_FALSE(cpu->jpegFallbackReason().empty());
  const ImageRgba8 decoded = decodeJpeg(out.bytes);
  EXPECT_EQ(decoded.width, 160);
  EXPECT_EQ(decoded.height, 120);
  EXPECT_GT(psnrRgb(decoded, scratch), 30.0);
  EXPECT_GE(out.encodeMs, 0.0);
}

}  // namespace
}  // namespace unveil
