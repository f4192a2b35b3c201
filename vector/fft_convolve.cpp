// Binning + FFT convolution on the CPU with FFTW (single precision, threaded), and the sizes both FFT paths share.
#include "vector/fft_convolve.h"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <numbers>
#include <string>

#include "vector/parallel.h"

namespace unveil::vector {

namespace {

// FFTW's planner is not thread-safe, and its thread support is set up once per process.
std::mutex& plannerMutex() {
  static std::mutex mutex;
  return mutex;
}

void initFftwThreads() {
  static std::once_flag once;
  std::call_once(once, [] { fftwf_init_threads(); });
}

struct FftwFree {
  void operator()(float* p) const { fftwf_free(p); }
};
struct PlanDestroy {
  void operator()(fftwf_plan_s* p) const {
    std::lock_guard<std::mutex> lock(plannerMutex());
    fftwf_destroy_plan(p);
  }
};
using PlanPtr = std::unique_ptr<fftwf_plan_s, PlanDestroy>;

std::string gib(std::uint64_t bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.2f GiB", static_cast<double>(bytes) / static_cast<double>(1ull << 30));
  return text;
}

}  // namespace

int fftFriendlySize(int minimum) {
  for (int n = std::max(1, minimum);; ++n) {
    int m = n;
    for (const int p : {2, 3, 5, 7}) {
      while (m % p == 0) m /= p;
    }
    if (m == 1) return n;
  }
}

FftLayout fftLayout(Vec3i dims, double radiusVoxels) {
  const int r = static_cast<int>(std::floor(radiusVoxels));
  FftLayout layout;
  layout.padded = {fftFriendlySize(dims.x + r), fftFriendlySize(dims.y + r), fftFriendlySize(dims.z + r)};
  layout.complexX = layout.padded.x / 2 + 1;
  return layout;
}

std::uint64_t fftWorkBytes(Vec3i dims, double radiusVoxels) {
  const std::uint64_t grid = static_cast<std::uint64_t>(dims.x) * static_cast<std::uint64_t>(dims.y) *
                             static_cast<std::uint64_t>(dims.z) * sizeof(float);
  return fftLayout(dims, radiusVoxels).bufferBytes() + grid;
}

void checkFftMemory(Vec3i dims, double radiusVoxels, const VolumeLimits& limits) {
  const std::uint64_t need = fftWorkBytes(dims, radiusVoxels);
  if (need > limits.maxBytes) {
    const FftLayout layout = fftLayout(dims, radiusVoxels);
    throw RasterError("grid too large for the FFT path: its padded " + std::to_string(layout.padded.x) + " x " +
                      std::to_string(layout.padded.y) + " x " + std::to_string(layout.padded.z) +
                      " transform and the output need " + gib(need) + ", over the memory limit of " +
                      gib(limits.maxBytes) + " (--max-gib); use --method separable or a smaller grid");
  }
}

std::vector<float> tapSpectrum(const std::vector<float>& taps, int n, int count) {
  const int r = static_cast<int>(taps.size() / 2);
  std::vector<float> spectrum(static_cast<std::size_t>(count));
  for (int k = 0; k < count; ++k) {
    double sum = taps[static_cast<std::size_t>(r)];
    for (int j = 1; j <= r; ++j) {
      sum += 2.0 * taps[static_cast<std::size_t>(r + j)] * std::cos(2.0 * std::numbers::pi * j * k / n);
    }
    spectrum[static_cast<std::size_t>(k)] = static_cast<float>(sum);
  }
  return spectrum;
}

void fftConvolveSamples(const std::vector<Sample>& samples, Vec3i dims, float* grid, const RasterOptions& options) {
  checkFftMemory(dims, options.radiusVoxels, options.limits);
  const FftLayout layout = fftLayout(dims, options.radiusVoxels);
  const int threads = workerCount(options.threads);
  const std::uint64_t rowPitch = layout.realRowPitch(), slicePitch = layout.realSlicePitch();
  std::unique_ptr<float, FftwFree> buffer(static_cast<float*>(fftwf_malloc(layout.bufferBytes())));
  if (!buffer) throw RasterError("FFT path: could not allocate " + gib(layout.bufferBytes()));
  float* data = buffer.get();
  auto* spectrum = reinterpret_cast<fftwf_complex*>(data);
  const Vec3i n = layout.padded;

  // Plans before the data: FFTW_ESTIMATE leaves the arrays alone, and planning is serialised process-wide.
  PlanPtr forward, backward;
  {
    initFftwThreads();
    std::lock_guard<std::mutex> lock(plannerMutex());
    fftwf_plan_with_nthreads(threads);
    forward.reset(fftwf_plan_dft_r2c_3d(n.z, n.y, n.x, data, spectrum, FFTW_ESTIMATE));
    backward.reset(fftwf_plan_dft_c2r_3d(n.z, n.y, n.x, spectrum, data, FFTW_ESTIMATE));
  }
  if (!forward || !backward) throw RasterError("FFT path: FFTW could not plan the transform");

  parallelRanges(n.z, threads, [&](int z0, int z1) {
    std::memset(data + static_cast<std::uint64_t>(z0) * slicePitch, 0,
                static_cast<std::uint64_t>(z1 - z0) * slicePitch * sizeof(float));
  });
  binSamples(samples, dims, rowPitch, slicePitch, data, options);
  fftwf_execute(forward.get());
  if (options.progress) options.progress("fft forward", 1.0);

  const std::vector<float> taps = gaussianTaps(options.radiusVoxels);
  const std::vector<float> sx = tapSpectrum(taps, n.x, layout.complexX);
  const std::vector<float> sy = tapSpectrum(taps, n.y, n.y);
  const std::vector<float> sz = tapSpectrum(taps, n.z, n.z);
  // FFTW's transforms are unnormalised: the round trip multiplies by the voxel count.
  const float scale = static_cast<float>(1.0 / (static_cast<double>(n.x) * n.y * n.z));
  parallelRanges(n.z, threads, [&](int z0, int z1) {
    for (int z = z0; z < z1; ++z) {
      for (int y = 0; y < n.y; ++y) {
        const float wzy = scale * sz[static_cast<std::size_t>(z)] * sy[static_cast<std::size_t>(y)];
        fftwf_complex* row = spectrum + (static_cast<std::uint64_t>(z) * n.y + static_cast<std::uint64_t>(y)) *
                                            static_cast<std::uint64_t>(layout.complexX);
        for (int x = 0; x < layout.complexX; ++x) {
          const float w = wzy * sx[static_cast<std::size_t>(x)];
          row[x][0] *= w;
          row[x][1] *= w;
        }
      }
    }
  });
  fftwf_execute(backward.get());
  if (options.progress) options.progress("fft inverse", 1.0);

  const std::uint64_t nx = static_cast<std::uint64_t>(dims.x), nxy = nx * static_cast<std::uint64_t>(dims.y);
  parallelRanges(dims.z, threads, [&](int z0, int z1) {
    for (int z = z0; z < z1; ++z) {
      for (int y = 0; y < dims.y; ++y) {
        std::memcpy(grid + static_cast<std::uint64_t>(z) * nxy + static_cast<std::uint64_t>(y) * nx,
                    data + static_cast<std::uint64_t>(z) * slicePitch + static_cast<std::uint64_t>(y) * rowPitch,
                    nx * sizeof(float));
      }
    }
  });
}

}  // namespace unveil::vector
