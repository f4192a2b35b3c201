// CUDA backend parity with the CPU reference (named tolerances), and the lens invariants on the GPU itself.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/io/volume_loader.h"
#include "render/image/image.h"

namespace unveil {
namespace {

// Hardware trilinear filtering uses 8-bit interpolation weights, so sharp transfer-function edges can flip a
// few samples between backends: bound the worst channel and the share of visibly different pixels.
constexpr int kMaxChannelDifference = 48;
constexpr int kVisibleDifference = 8;
constexpr double kMaxShareVisiblyDifferent = 0.02;
// Precomputed normals are another estimator (8-bit, interpolated normals rather than differences of the
// interpolated field): shading at surfaces moves by more, so they get their own bounds.
constexpr int kPrecomputedMaxChannelDifference = 96;
constexpr double kPrecomputedMaxShareVisiblyDifferent = 0.04;

std::filesystem::path dataDir() {
  if (const char* env = std::getenv("UNVEIL_SHARED_DATA_DIR")) return env;
  return UNVEIL_SHARED_DATA_DIR;
}

struct Comparison {
  int maxDiff = 0;
  double shareVisible = 0.0;
};

Comparison compare(const ImageRgba8& a, const ImageRgba8& b) {
  Comparison c;
  std::size_t visible = 0;
  for (std::size_t i = 0; i < a.pixels.size(); i += 4) {
    int d = 0;
    for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(a.pixels[i + k]) - int(b.pixels[i + k])));
    c.maxDiff = std::max(c.maxDiff, d);
    if (d > kVisibleDifference) ++visible;
  }
  c.shareVisible = static_cast<double>(visible) / static_cast<double>(a.pixels.size() / 4);
  return c;
}

void writeOnFailure(const std::string& name, const ImageRgba8& cpu, const ImageRgba8& gpu) {
  const std::string base = std::string(UNVEIL_TEST_OUTPUT_DIR) + "/" + name;
  writeImageFile(base + "-cpu.png", cpu);
  writeImageFile(base + "-cuda.png", gpu);
  ImageRgba8 diff(cpu.width, cpu.height);
  for (std::size_t i = 0; i < cpu.pixels.size(); i += 4) {
    int d = 0;
    for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(cpu.pixels[i + k]) - int(gpu.pixels[i + k])));
    diff.pixels[i] = static_cast<std::uint8_t>(std::min(255, d * 8));
    diff.pixels[i + 3] = 255;
  }
  writeImageFile(base + "-diff.png", diff);
}

class GpuParity : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!cudaBackendAvailable()) GTEST_SKIP() << "no CUDA device";
    cuda_ = makeCudaBackend(0);
    // The GPU's default gradients; the CPU backend's own default is precomputed normals.
    cpu_ = makeCpuBackend(0, GradientMode::kCentralDifferences);
  }

  void expectParity(const std::string& name, const LoadedVolume& volume, const RenderView& view,
                    int maxChannelDifference = kMaxChannelDifference,
                    double maxShareVisiblyDifferent = kMaxShareVisiblyDifferent) {
    const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
    ImageRgba8 a, b;
    cpu_->render(volume, frame, a);
    cuda_->render(volume, frame, b);
    const Comparison c = compare(a, b);
    const bool ok = c.maxDiff <= maxChannelDifference && c.shareVisible <= maxShareVisiblyDifferent;
    if (!ok) writeOnFailure(name, a, b);
    EXPECT_LE(c.maxDiff, maxChannelDifference) << name;
    EXPECT_LE(c.shareVisible, maxShareVisiblyDifferent) << name;
    std::printf("%s: max channel difference %d, %.4f%% of pixels above %d\n", name.c_str(), c.maxDiff,
                100.0 * c.shareVisible, kVisibleDifference);
  }

  std::unique_ptr<RenderBackend> cuda_, cpu_;
};

RenderView demoView(bool lens, bool explicitTarget = false) {
  RenderView view;
  view.width = 640;
  view.height = 480;
  view.camera = demoBagDefaultCamera();
  if (lens) {
    LensSettings l;
    const CameraFrame cam = makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up, 40.f, 640, 480);
    projectToScreen(cam, demoBagLayout().visibleTip, l.centerPx);
    l.radiusPx = 140.f;
    if (explicitTarget) {
      l.target = demoBagLayout().visibleTip;
      l.standoffMm = 30.f;
    }
    view.lens = l;
  }
  return view;
}

TEST_F(GpuParity, DemoBagWithAndWithoutLens) {
  const LoadedVolume bag("demo", makeDemoBag(192));
  for (bool lens : {false, true})
    for (bool shading : {false, true}) {
      RenderView view = demoView(lens);
      view.shading.enabled = shading;
      expectParity(std::string("demo-lens") + (lens ? "1" : "0") + "-shading" + (shading ? "1" : "0"), bag, view);
    }
}

TEST_F(GpuParity, PrecomputedGradientsShadeLikeCentralDifferences) {
  const LoadedVolume bag("demo", makeDemoBag(192));
  cuda_ = makeCudaBackend(0, 0, GradientMode::kPrecomputed);
  RenderView view = demoView(true);
  expectParity("demo-precomputed-gradients", bag, view, kPrecomputedMaxChannelDifference,
               kPrecomputedMaxShareVisiblyDifferent);
  // Against the CPU with the same normals, the images agree as closely as with central differences on both.
  cpu_ = makeCpuBackend(0, GradientMode::kPrecomputed);
  expectParity("demo-precomputed-gradients-both", bag, view);
}

TEST_F(GpuParity, RealComputedTomography) {
  const auto path = dataDir() / "ct/vtk-js-datasets/tooth.nrrd";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not present";
  const LoadedVolume tooth("tooth", loadVolume(path));
  RenderView view;
  view.width = 400;
  view.height = 400;
  const Vec3f c = tooth.volume.extentMm() * 0.5f;
  view.camera = CameraSettings{c + normalize(Vec3f{0.5f, -1.f, 0.4f}) * (2.2f * length(tooth.volume.extentMm())), c,
                               Vec3f{0, 0, 1}, 35.f};
  view.transferFunction = transferFunctionPreset("ct-bone");
  expectParity("tooth", tooth, view);
  LensSettings l;
  l.centerPx = {200, 200};
  l.radiusPx = 90.f;
  view.lens = l;
  expectParity("tooth-lens", tooth, view);
}

TEST_F(GpuParity, LensInvariantsHoldOnTheGpu) {
  const LoadedVolume bag("demo", makeDemoBag(128));
  RenderView plainView = demoView(false);
  RenderView lensView = demoView(true, true);
  ImageRgba8 plain, lensed, zero;
  cuda_->render(bag, prepareFrame(bag.volume, &bag.ranges, plainView), plain);
  cuda_->render(bag, prepareFrame(bag.volume, &bag.ranges, lensView), lensed);
  const LensSettings& l = *lensView.lens;
  for (int y = 0; y < plain.height; ++y)
    for (int x = 0; x < plain.width; ++x) {
      const float dx = static_cast<float>(x) + 0.5f - l.centerPx.x, dy = static_cast<float>(y) + 0.5f - l.centerPx.y;
      if (std::sqrt(dx * dx + dy * dy) < l.radiusPx) continue;
      ASSERT_EQ(std::memcmp(plain.at(x, y), lensed.at(x, y), 3), 0) << "outside pixel " << x << "," << y;
    }
  lensView.lens->progress = 0.f;
  cuda_->render(bag, prepareFrame(bag.volume, &bag.ranges, lensView), zero);
  EXPECT_EQ(zero.pixels, plain.pixels);
  // Skipping never changes the image.
  plainView.emptySpaceSkipping = false;
  ImageRgba8 full;
  cuda_->render(bag, prepareFrame(bag.volume, &bag.ranges, plainView), full);
  EXPECT_EQ(full.pixels, plain.pixels);
}

TEST_F(GpuParity, VolumeBeyondTheBudgetIsRefusedCleanly) {
  // A volume that does not fit is refused with a message, and the resident one stays usable.
  auto cuda = makeCudaBackend(0, 1ull << 20);
  const LoadedVolume small("small", makeDemoBag(32)), big("big", makeDemoBag(128));
  cuda->addVolume(small);
  EXPECT_EQ(cuda->residentBytes(small), small.volume.memoryBytes());
  try {
    cuda->addVolume(big);
    ADD_FAILURE() << "a 4 MiB volume was admitted under a 1 MiB budget";
  } catch (const BackendError& e) {
    EXPECT_NE(std::string(e.what()).find("MiB"), std::string::npos) << e.what();
  }
  EXPECT_EQ(cuda->residentBytes(big), 0u);
  ImageRgba8 img;
  RenderView view = demoView(false);
  view.width = 64;
  view.height = 48;
  cuda->render(small, prepareFrame(small.volume, &small.ranges, view), img);
  EXPECT_EQ(img.width, 64);
}

}  // namespace
}  // namespace unveil

namespace unveil {
namespace {

// JPEG from the card: decodes to the right size, close to the rendered frame, and close to TurboJPEG's.
constexpr double kMinJpegPsnrDb = 32.0;
constexpr double kMaxEncoderPsnrGapDb = 3.0;

TEST(GpuJpeg, EncodesOnTheCardUnlessDisabled) {
  if (!cudaBackendAvailable()) GTEST_SKIP() << "no CUDA device";
  auto cuda = makeCudaBackend(0);
  const char* env = std::getenv("UNVEIL_NVJPEG_LIBRARY");
  const bool disabled = env && std::string(env) == "none";
  const LoadedVolume bag("demo", makeDemoBag(128));
  RenderView view = demoView(false);
  view.width = 1280;
  view.height = 720;
  const PreparedFrame frame = prepareFrame(bag.volume, &bag.ranges, view);
  JpegEncoder cpuEncoder;
  ImageRgba8 scratch, reference;
  cuda->render(bag, frame, reference);
  for (int quality : {85, 95}) {
    JpegSettings settings;
    settings.quality = quality;
    const EncodedImage gpu = cuda->renderJpeg(bag, frame, settings, cpuEncoder, scratch);
    EXPECT_EQ(gpu.encoder, disabled ? "turbojpeg" : "nvjpeg") << cuda->jpegFallbackReason();
    EXPECT_EQ(cuda->jpegEncoderName(), gpu.encoder);
    const ImageRgba8 decoded = decodeJpeg(gpu.bytes);
    ASSERT_EQ(decoded.width, 1280);
    ASSERT_EQ(decoded.height, 720);
    const double psnr = psnrRgb(decoded, reference);
    const double cpuPsnr = psnrRgb(decodeJpeg(cpuEncoder.encode(reference, settings)), reference);
    std::printf("quality %d: %s %zu bytes, PSNR %.2f dB (TurboJPEG %.2f dB), encode %.3f ms\n", quality,
                gpu.encoder.c_str(), gpu.bytes.size(), psnr, cpuPsnr, gpu.encodeMs);
    EXPECT_GT(psnr, kMinJpegPsnrDb);
    EXPECT_LT(std::fabs(psnr - cpuPsnr), kMaxEncoderPsnrGapDb);
  }
}

}  // namespace
}  // namespace unveil
