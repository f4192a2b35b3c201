// Rasteriser tests: analytic tube profile, splat/separable/FFT agreement, resampling rule, mass, memory, errors.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "vector/fft_convolve.h"
#include "vector/rasterizer.h"

namespace unveil::vector {
namespace {

GridGeometry unitGrid(Vec3i dims) {
  GridGeometry g;
  g.dims = dims;
  return g;
}

std::vector<Polyline> randomPolylines(unsigned seed, int count, double lo, double hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> coord(lo, hi);
  std::uniform_int_distribution<int> length(2, 12);
  std::vector<Polyline> lines;
  for (int i = 0; i < count; ++i) {
    Polyline line;
    line.id = std::to_string(i);
    const int n = length(rng);
    for (int k = 0; k < n; ++k) line.points.push_back({coord(rng), coord(rng), coord(rng)});
    lines.push_back(line);
  }
  return lines;
}

double sumOf(const Volume& v) {
  double s = 0;
  const float* p = v.voxels<float>();
  for (std::uint64_t i = 0; i < v.voxelCount(); ++i) s += p[i];
  return s;
}

TEST(Rasterizer, StraightLineGivesAnalyticGaussianTube) {
  // A line along x through voxel centres (y = z = 16): far from its ends the cross-section is a 2-D Gaussian with
  // sigma = R / 3 whose integral is the line's mass per voxel length (1 mm per voxel here).
  for (const RasterMethod method : {RasterMethod::kSeparable, RasterMethod::kSplat}) {
    RasterOptions options;
    options.radiusVoxels = 6;
    options.method = method;
    options.normalize = RasterNormalize::kNone;
    const std::vector<Polyline> lines{{"line", {{0.5, 16.5, 16.5}, {63.5, 16.5, 16.5}}}};
    const RasterResult result = rasterize(lines, unitGrid({64, 33, 33}), options);
    const double sigma = options.radiusVoxels / kSigmaPerRadius;
    // Truncation at R keeps this fraction of a 1-D Gaussian's mass: the discrete taps are renormalised to it.
    const std::vector<float> taps = gaussianTaps(options.radiusVoxels);
    for (int dy = -6; dy <= 6; ++dy) {
      for (int dz = -6; dz <= 6; ++dz) {
        const double r2 = dy * dy + dz * dz;
        const double analytic = std::exp(-r2 / (2 * sigma * sigma)) / (2 * std::numbers::pi * sigma * sigma);
        const double discrete = static_cast<double>(taps[static_cast<std::size_t>(dy + 6)]) * taps[static_cast<std::size_t>(dz + 6)];
        const float got = result.volume.rawAt(32, 16 + dy, 16 + dz);
        // Samples are up to R/2 apart along the line; the truncated kernel does not smooth that spacing away
        // completely, leaving a ripple along x of the order of the truncated tail (0.3 %).
        const double peak = static_cast<double>(taps[6]) * taps[6];
        EXPECT_NEAR(got, discrete, 0.005 * peak) << rasterMethodName(method) << " dy=" << dy << " dz=" << dz;
        // Within 1.5 % of the peak of the continuous profile (truncation at 3 sigma and sampling cause the rest).
        EXPECT_NEAR(got, analytic, 0.015 / (2 * std::numbers::pi * sigma * sigma)) << dy << "," << dz;
      }
    }
  }
}

double worstDifference(const Volume& a, const Volume& b) {
  double worst = 0;
  for (std::uint64_t i = 0; i < a.voxelCount(); ++i) {
    worst = std::max(worst, std::abs(double(a.voxels<float>()[i]) - b.voxels<float>()[i]));
  }
  return worst;
}

TEST(Rasterizer, SplatAndSeparableAgreeOnRandomPolylines) {
  for (const double radius : {3.0, 5.0}) {
    const auto lines = randomPolylines(7, 40, 0, 100);
    RasterOptions options;
    options.grid = {48, 40, 36};
    options.radiusVoxels = radius;
    options.normalize = RasterNormalize::kLinear;
    options.method = RasterMethod::kSplat;
    const RasterResult splat = rasterize(lines, options);
    options.method = RasterMethod::kSeparable;
    const RasterResult separable = rasterize(lines, options);
    const double worst = worstDifference(splat.volume, separable.volume);
    EXPECT_LE(worst, kMethodAgreementTolerance) << "radius " << radius;
    std::printf("radius %.0f: max |splat - separable| = %.4f of the maximum\n", radius, worst);
  }
}

TEST(Rasterizer, FftAgreesWithSplatAndWithSeparable) {
  // Odd, unequal axes: the padded transform sizes differ per axis and from the grid.
  for (const double radius : {3.0, 5.0, 8.5}) {
    const auto lines = randomPolylines(13, 40, 0, 100);
    RasterOptions options;
    options.grid = {47, 40, 35};
    options.radiusVoxels = radius;
    options.normalize = RasterNormalize::kLinear;
    options.method = RasterMethod::kSplat;
    const RasterResult splat = rasterize(lines, options);
    options.method = RasterMethod::kSeparable;
    const RasterResult separable = rasterize(lines, options);
    options.method = RasterMethod::kFft;
    const RasterResult fft = rasterize(lines, options);
    ASSERT_EQ(fft.methodUsed, RasterMethod::kFft);
    const double vsSplat = worstDifference(fft.volume, splat.volume);
    const double vsSeparable = worstDifference(fft.volume, separable.volume);
    EXPECT_LE(vsSplat, kMethodAgreementTolerance) << "radius " << radius;
    // Same binning, same truncated kernel: only float rounding of the transforms separates them.
    EXPECT_LE(vsSeparable, kFftRoundingTolerance) << "radius " << radius;
    std::printf("radius %.1f: max |fft - splat| = %.4f, |fft - separable| = %.2e of the maximum\n", radius, vsSplat,
                vsSeparable);
  }
}

TEST(Rasterizer, FftSizesAndKernelSpectrum) {
  EXPECT_EQ(fftFriendlySize(503), 504);
  EXPECT_EQ(fftFriendlySize(129), 135);
  EXPECT_EQ(fftFriendlySize(1), 1);
  const FftLayout layout = fftLayout({500, 128, 33}, 3.0);
  EXPECT_EQ(layout.padded.x, 504);
  EXPECT_EQ(layout.padded.y, 135);
  EXPECT_EQ(layout.padded.z, 36);
  EXPECT_EQ(layout.complexX, 253);
  // The taps sum to one, so the spectrum is one at zero frequency and falls off towards Nyquist.
  const std::vector<float> spectrum = tapSpectrum(gaussianTaps(3.0), 64, 33);
  EXPECT_NEAR(spectrum[0], 1.f, 1e-6);
  for (std::size_t k = 1; k < spectrum.size(); ++k) EXPECT_LT(spectrum[k], spectrum[k - 1] + 1e-6f);
}

TEST(Rasterizer, FftRefusesGridsOverTheMemoryLimit) {
  const auto lines = randomPolylines(17, 5, 0, 50);
  RasterOptions options;
  options.grid = {64, 64, 64};
  options.method = RasterMethod::kFft;
  // The output grid fits (1 MiB), the transform buffer beside it does not.
  options.limits.maxBytes = 2ull << 20;
  ASSERT_GT(fftWorkBytes(options.grid, options.radiusVoxels), options.limits.maxBytes);
  try {
    rasterize(lines, options);
    FAIL() << "expected a RasterError";
  } catch (const RasterError& e) {
    EXPECT_NE(std::string(e.what()).find("FFT"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--max-gib"), std::string::npos) << e.what();
  }
  // kAuto never picks a path that does not fit: with a model where transforms are cheap, the FFT wins a wide
  // kernel until the memory limit excludes it.
  RasterCostModel cheapFft;
  cheapFft.fftPerVoxelLog2Ns = 0.1;
  EXPECT_EQ(chooseMethod(1'000'000, {256, 256, 256}, 20.0, {}, cheapFft), RasterMethod::kFft);
  VolumeLimits small;
  small.maxBytes = 100ull << 20;
  EXPECT_EQ(chooseMethod(1'000'000, {256, 256, 256}, 20.0, small, cheapFft), RasterMethod::kSeparable);
  // The measured CPU model: the passes stay cheaper than FFTW for R = 12 (as measured), FFTW wins at R = 40.
  EXPECT_EQ(chooseMethod(1'000'000, {256, 256, 256}, 12.0), RasterMethod::kSeparable);
  EXPECT_EQ(chooseMethod(1'000'000, {512, 512, 512}, 40.0), RasterMethod::kFft);
}

TEST(Rasterizer, ResamplingKeepsSamplesCloserThanHalfTheRadius) {
  const auto lines = randomPolylines(11, 20, -50, 50);
  RasterOptions options;
  options.grid = {40, 50, 30};  // anisotropic voxels: the rule holds in voxel units
  for (const double radius : {1.0, 3.0, 4.5}) {
    options.radiusVoxels = radius;
    const GridGeometry g = fitGrid(lines, options);
    for (const Polyline& line : lines) {
      const auto samples = resamplePolylines({line}, g, options);
      ASSERT_GE(samples.size(), line.points.size());
      for (std::size_t i = 1; i < samples.size(); ++i) {
        const double d = std::hypot(samples[i].x - samples[i - 1].x, samples[i].y - samples[i - 1].y,
                                    samples[i].z - samples[i - 1].z);
        EXPECT_LT(d, radius / 2 + 1e-4);
      }
    }
  }
}

TEST(Rasterizer, ConvolutionConservesMass) {
  const auto lines = randomPolylines(3, 25, 0, 80);
  double lengthMm = 0;
  for (const auto& line : lines) {
    for (std::size_t i = 1; i < line.points.size(); ++i) {
      const auto& a = line.points[i - 1];
      const auto& b = line.points[i];
      lengthMm += std::hypot(b.x - a.x, b.y - a.y, b.z - a.z);
    }
  }
  RasterOptions options;
  options.grid = {40, 36, 32};
  options.normalize = RasterNormalize::kNone;
  for (const RasterMethod method : {RasterMethod::kSplat, RasterMethod::kSeparable, RasterMethod::kFft}) {
    options.method = method;
    options.weight = RasterWeight::kLength;
    RasterResult r = rasterize(lines, options);
    EXPECT_NEAR(r.totalMass, lengthMm, 1e-3 * lengthMm);
    EXPECT_NEAR(sumOf(r.volume), r.totalMass, 1e-4 * r.totalMass) << rasterMethodName(method);
    options.weight = RasterWeight::kTrack;
    r = rasterize(lines, options);
    EXPECT_NEAR(sumOf(r.volume), double(lines.size()), 1e-4 * double(lines.size()));
    options.weight = RasterWeight::kPoint;
    r = rasterize(lines, options);
    EXPECT_NEAR(sumOf(r.volume), double(r.sampleCount), 1e-4 * double(r.sampleCount));
  }
}

TEST(Rasterizer, NormalisationAndUint16) {
  const auto lines = randomPolylines(5, 10, 0, 50);
  RasterOptions options;
  options.grid = {32, 32, 32};
  for (const RasterNormalize n : {RasterNormalize::kLinear, RasterNormalize::kLog}) {
    options.normalize = n;
    options.type = VoxelType::kUint16;
    const RasterResult r = rasterize(lines, options);
    ASSERT_EQ(r.volume.type(), VoxelType::kUint16);
    std::uint16_t hi = 0;
    for (std::uint64_t i = 0; i < r.volume.voxelCount(); ++i) hi = std::max(hi, r.volume.voxels<std::uint16_t>()[i]);
    EXPECT_EQ(hi, 65535);
    options.type = VoxelType::kFloat32;
    const RasterResult f = rasterize(lines, options);
    float fmax = 0, fmin = 1;
    for (std::uint64_t i = 0; i < f.volume.voxelCount(); ++i) {
      fmax = std::max(fmax, f.volume.voxels<float>()[i]);
      fmin = std::min(fmin, f.volume.voxels<float>()[i]);
    }
    EXPECT_FLOAT_EQ(fmax, 1.f);
    EXPECT_GE(fmin, 0.f);
  }
}

TEST(Rasterizer, AutoPicksTheCheaperPath) {
  EXPECT_EQ(chooseMethod(100, {500, 500, 500}, 3), RasterMethod::kSplat);
  EXPECT_EQ(chooseMethod(10'000'000, {500, 500, 500}, 3), RasterMethod::kSeparable);
  EXPECT_EQ(chooseMethod(10'000'000, {64, 64, 64}, 3), RasterMethod::kSeparable);
}

TEST(Rasterizer, RejectsBadInputWithClearErrors) {
  RasterOptions options;
  options.grid = {32, 32, 32};
  const auto expectError = [&](const std::vector<Polyline>& lines, const RasterOptions& o, const std::string& part) {
    try {
      rasterize(lines, o);
      ADD_FAILURE() << "no error, expected '" << part << "'";
    } catch (const RasterError& e) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    }
  };
  expectError({{"a", {{0, 0, 0}, {std::nan(""), 1, 1}}}}, options, "track 0 ('a') point 1 has a NaN");
  expectError({{"a", {{0, 0, 0}, {1, 1, 1}}}, {"b", {}}}, options, "track 1 ('b') is empty");
  expectError({}, options, "no polylines");
  RasterOptions big = options;
  big.grid = {500, 500, 500};
  big.limits.maxBytes = 100ull << 20;
  expectError({{"a", {{0, 0, 0}, {1, 1, 1}}}}, big, "grid too large");
  RasterOptions tiny = options;
  tiny.grid = {6, 32, 32};
  expectError({{"a", {{0, 0, 0}, {1, 1, 1}}}}, tiny, "too small for kernel radius");
  RasterOptions zeroRadius = options;
  zeroRadius.radiusVoxels = 0.5;
  expectError({{"a", {{0, 0, 0}, {1, 1, 1}}}}, zeroRadius, "kernel radius");
}

}  // namespace
}  // namespace unveil::vector
