// Polylines -> density volume: resampling, accumulation and a 3-D Gaussian, by splatting, separable passes or FFT.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "render/volume/volume.h"
#include "vector/polyline.h"

namespace unveil::vector {

enum class RasterMethod { kAuto, kSplat, kSeparable, kFft };
// kAuto: the GPU when the build has CUDA and a device is present, else the CPU.
enum class RasterDevice { kAuto, kCpu, kCuda };
// kPoint: every resampled sample adds 1. kLength: a sample adds the polyline length (mm) it stands for, so a
// track's mass is its length. kTrack: length weights scaled so that every track adds 1 in total.
enum class RasterWeight { kPoint, kLength, kTrack };
// kNone keeps the raw density (float32 only; used to check mass conservation). kLinear: v / max.
// kLog: log(1 + v / floor) / log(1 + max / floor), floor = kLogFloorFraction * max, which keeps faint tracks visible.
enum class RasterNormalize { kNone, kLinear, kLog };

// Splat and the binned paths (separable, FFT) differ because binning deposits a point trilinearly onto its 8 neighbours before the
// convolution; relative to the volume's maximum they agree within this bound (tests/vector checks it).
inline constexpr double kMethodAgreementTolerance = 0.08;
// FFT and separable passes bin identically and apply the same truncated kernel: they differ by float rounding
// of the transforms only, relative to the maximum.
inline constexpr double kFftRoundingTolerance = 1e-4;
inline constexpr double kLogFloorFraction = 1e-3;
// Volume refuses voxels larger than a kilometre (in its millimetre units).
inline constexpr double kMaxVoxelSpacingMm = 1e6;
// sigma = radius / kSigmaPerRadius: the truncated tail beyond R holds about 0.3 % of a 1-D Gaussian.
inline constexpr double kSigmaPerRadius = 3.0;
// The automatic choice's cost model: nanoseconds per unit of work on the CPU, fitted to the benchmark
// (bench/RESULTS.md, 2026-12-13). The separable passes are bound by memory more than by taps, so the FFT (whose
// cost does not grow with the radius) wins only for radii above about 27 voxels; a parameter, so that another
// machine's measurements can replace it.
struct RasterCostModel {
  double splatPerTapNs = 2.5;              // one of (2 floor(R) + 1)^3 scattered adds per sample
  double binPerSampleNs = 40.0;            // eight trilinear adds
  double separablePassPerVoxelNs = 8.0;    // one pass's memory traffic
  double separableTapPerVoxelNs = 0.3;     // one tap of one pass
  double fftPerVoxelLog2Ns = 2.5;          // both transforms, per padded voxel and log2(padded voxels)
};

struct RasterOptions {
  Vec3i grid{500, 500, 500};
  double radiusVoxels = 3.0;
  RasterMethod method = RasterMethod::kAuto;
  RasterDevice device = RasterDevice::kCpu;
  RasterWeight weight = RasterWeight::kLength;
  RasterNormalize normalize = RasterNormalize::kLinear;
  VoxelType type = VoxelType::kFloat32;  // kFloat32 or kUint16
  VolumeLimits limits;
  int threads = 0;  // 0: hardware concurrency
  // stage ("resample", "accumulate", "convolve x", ...) and fraction of that stage done; called from one thread.
  std::function<void(const std::string&, double)> progress;
};

// Where the grid lies: voxel (i, j, k) has its centre at originMm + (i + 0.5, j + 0.5, k + 0.5) * spacingMm.
struct GridGeometry {
  Vec3i dims{};
  double originMm[3] = {0, 0, 0};
  double spacingMm[3] = {1, 1, 1};
};

struct RasterResult {
  Volume volume;
  GridGeometry geometry;
  RasterMethod methodUsed = RasterMethod::kAuto;
  RasterDevice deviceUsed = RasterDevice::kCpu;
  std::uint64_t sampleCount = 0;  // after resampling
  double rawMax = 0;              // density maximum before normalisation
  double totalMass = 0;           // sum of all sample weights
};

// Thrown for NaN/infinite coordinates, empty tracks, impossible options and grids over the memory limit.
class RasterError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The grid box: the data's bounding box grown by radius + 1 voxels on every side, so no footprint is cut.
GridGeometry fitGrid(const std::vector<Polyline>& lines, const RasterOptions& options);

// One sample after resampling, in continuous voxel coordinates (voxel centres at integers).
struct Sample {
  float x, y, z, weight;
};
// Every segment is cut into equal pieces shorter than radius / 2 voxels (measured in voxel units).
std::vector<Sample> resamplePolylines(const std::vector<Polyline>& lines, const GridGeometry& geometry,
                                      const RasterOptions& options);

// The normalised 1-D kernel, taps -floor(R) .. floor(R), sampled at offset `shift` (in voxels) from the centre.
std::vector<float> gaussianTaps(double radiusVoxels, double shift = 0.0);

// Which path kAuto picks on the CPU for this many samples on this grid; FFT only where its padded grid and the
// output fit in limits.maxBytes.
RasterMethod chooseMethod(std::uint64_t samples, Vec3i grid, double radiusVoxels, const VolumeLimits& limits = {},
                          const RasterCostModel& model = {});

// Trilinear deposit (mass-conserving) into a grid of dims whose rows lie rowPitch floats apart and slices
// slicePitch floats apart (the FFT path bins straight into its padded buffer).
void binSamples(const std::vector<Sample>& samples, Vec3i dims, std::uint64_t rowPitch, std::uint64_t slicePitch,
                float* grid, const RasterOptions& options);

RasterResult rasterize(const std::vector<Polyline>& lines, const RasterOptions& options);
// Same, on a grid the caller placed.
RasterResult rasterize(const std::vector<Polyline>& lines, const GridGeometry& geometry, const RasterOptions& options);

const char* rasterMethodName(RasterMethod method);
const char* rasterDeviceName(RasterDevice device);

}  // namespace unveil::vector
