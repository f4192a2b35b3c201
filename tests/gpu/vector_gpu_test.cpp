// The CUDA rasterisation path against the CPU: both device methods, float and uint16 output; skips without a device.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "vector/rasterizer.h"
#if defined(UNVEIL_HAVE_CUDA)
#include "vector/cuda/gpu_rasterizer.h"
#endif

namespace unveil::vector {
namespace {

// Device atomics add in another order than the CPU's loops, and the device FFT rounds differently from FFTW:
// relative to the maximum, both stay far inside the CPU paths' own agreement bound.
constexpr double kDeviceTolerance = 1e-3;

bool haveDevice(std::string* why) {
#if defined(UNVEIL_HAVE_CUDA)
  return cuda::deviceAvailable(why);
#else
  *why = "this build has no CUDA";
  return false;
#endif
}

std::vector<Polyline> randomTracks(unsigned seed, int count) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> coord(0, 200);
  std::vector<Polyline> lines;
  for (int i = 0; i < count; ++i) {
    Polyline line{std::to_string(i), {}};
    for (int k = 0; k < 8; ++k) line.points.push_back({coord(rng), coord(rng), coord(rng)});
    lines.push_back(line);
  }
  return lines;
}

double worstDifference(const Volume& a, const Volume& b) {
  double worst = 0;
  for (std::uint64_t i = 0; i < a.voxelCount(); ++i) {
    const double va = a.type() == VoxelType::kFloat32 ? a.voxels<float>()[i] : a.voxels<std::uint16_t>()[i] / 65535.0;
    const double vb = b.type() == VoxelType::kFloat32 ? b.voxels<float>()[i] : b.voxels<std::uint16_t>()[i] / 65535.0;
    worst = std::max(worst, std::abs(va - vb));
  }
  return worst;
}

TEST(VectorGpu, DeviceMatchesCpuForBothMethods) {
  std::string why;
  if (!haveDevice(&why)) GTEST_SKIP() << why;
  const auto lines = randomTracks(21, 60);
  RasterOptions options;
  options.grid = {97, 80, 71};
  for (const double radius : {3.0, 6.0}) {
    for (const RasterNormalize normalize : {RasterNormalize::kLinear, RasterNormalize::kLog}) {
      for (const VoxelType type : {VoxelType::kFloat32, VoxelType::kUint16}) {
        options.radiusVoxels = radius;
        options.normalize = normalize;
        options.type = type;
        options.device = RasterDevice::kCpu;
        options.method = RasterMethod::kSeparable;
        const RasterResult cpu = rasterize(lines, options);
        for (const RasterMethod method : {RasterMethod::kSeparable, RasterMethod::kFft}) {
          options.device = RasterDevice::kCuda;
          options.method = method;
          const RasterResult gpu = rasterize(lines, options);
          ASSERT_EQ(gpu.deviceUsed, RasterDevice::kCuda);
          ASSERT_EQ(gpu.methodUsed, method);
          ASSERT_EQ(gpu.volume.type(), type);
          EXPECT_NEAR(gpu.rawMax, cpu.rawMax, 1e-4 * cpu.rawMax);
          const double worst = worstDifference(gpu.volume, cpu.volume);
          EXPECT_LE(worst, kDeviceTolerance) << rasterMethodName(method) << " radius " << radius;
          std::printf("%s R=%.0f %s %s: max |gpu - cpu| = %.2e\n", rasterMethodName(method), radius,
                      normalize == RasterNormalize::kLog ? "log" : "linear", type == VoxelType::kFloat32 ? "f32" : "u16",
                      worst);
        }
      }
    }
  }
}

TEST(VectorGpu, SplatIsRefusedOnTheDevice) {
  std::string why;
  if (!haveDevice(&why)) GTEST_SKIP() << why;
  RasterOptions options;
  options.grid = {32, 32, 32};
  options.device = RasterDevice::kCuda;
  options.method = RasterMethod::kSplat;
  EXPECT_THROW(rasterize(randomTracks(3, 4), options), RasterError);
}

TEST(VectorGpu, AutoDeviceFallsBackToTheCpuWithoutADevice) {
  std::string why;
  if (haveDevice(&why)) GTEST_SKIP() << "a device is present";
  RasterOptions options;
  options.grid = {32, 32, 32};
  options.device = RasterDevice::kAuto;
  EXPECT_EQ(rasterize(randomTracks(3, 4), options).deviceUsed, RasterDevice::kCpu);
  options.device = RasterDevice::kCuda;
  EXPECT_THROW(rasterize(randomTracks(3, 4), options), RasterError);
}

}  // namespace
}  // namespace unveil::vector
