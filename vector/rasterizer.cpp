// Rasterisation of polylines: resampling, then direct splatting or trilinear binning + Gaussian (separable or FFT).
#include "vector/rasterizer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <thread>

#include "vector/density_normalize.h"
#include "vector/fft_convolve.h"
#include "vector/parallel.h"
#if defined(UNVEIL_HAVE_CUDA)
#include "vector/cuda/gpu_rasterizer.h"
#endif

namespace unveil::vector {

namespace {

int threadCount(const RasterOptions& options) { return workerCount(options.threads); }

void report(const RasterOptions& options, const std::string& stage, double fraction) {
  if (options.progress) options.progress(stage, fraction);
}

int tapRadius(double radiusVoxels) { return static_cast<int>(std::floor(radiusVoxels)); }

void checkOptions(const RasterOptions& options) {
  if (!(options.radiusVoxels >= 1.0) || options.radiusVoxels > 64.0) {
    throw RasterError("kernel radius must lie in [1, 64] voxels");
  }
  if (options.type != VoxelType::kFloat32 && options.type != VoxelType::kUint16) {
    throw RasterError("value type must be float32 or uint16");
  }
  if (options.type == VoxelType::kUint16 && options.normalize == RasterNormalize::kNone) {
    throw RasterError("uint16 output needs a normalisation (linear or log)");
  }
}

RasterDevice resolveDevice(RasterDevice requested) {
  if (requested == RasterDevice::kCpu) return RasterDevice::kCpu;
#if defined(UNVEIL_HAVE_CUDA)
  std::string why;
  if (cuda::deviceAvailable(&why)) return RasterDevice::kCuda;
  if (requested == RasterDevice::kCuda) throw RasterError("--device cuda: " + why);
#else
  if (requested == RasterDevice::kCuda) throw RasterError("--device cuda: this build has no CUDA (nvcc was not found)");
#endif
  return RasterDevice::kCpu;
}

void checkLines(const std::vector<Polyline>& lines) {
  if (lines.empty()) throw RasterError("no polylines to rasterise");
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const Polyline& line = lines[i];
    if (line.points.empty()) throw RasterError("track " + std::to_string(i) + " ('" + line.id + "') is empty");
    for (std::size_t p = 0; p < line.points.size(); ++p) {
      const PointMm& q = line.points[p];
      if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) {
        throw RasterError("track " + std::to_string(i) + " ('" + line.id + "') point " + std::to_string(p) +
                          " has a NaN or infinite coordinate");
      }
    }
  }
}

// 1-D convolution of n values spaced `stride` apart (zero outside), through a scratch copy of the line.
void convolveLine(float* data, int n, std::uint64_t stride, const std::vector<float>& taps, std::vector<float>& scratch) {
  const int r = static_cast<int>(taps.size() / 2);
  scratch.assign(static_cast<std::size_t>(n + 2 * r), 0.f);
  for (int i = 0; i < n; ++i) scratch[static_cast<std::size_t>(i + r)] = data[static_cast<std::uint64_t>(i) * stride];
  for (int i = 0; i < n; ++i) {
    float sum = 0.f;
    const float* src = scratch.data() + i;
    for (std::size_t k = 0; k < taps.size(); ++k) sum += taps[k] * src[k];
    data[static_cast<std::uint64_t>(i) * stride] = sum;
  }
}

void separableConvolve(float* grid, Vec3i dims, const RasterOptions& options) {
  const std::vector<float> taps = gaussianTaps(options.radiusVoxels);
  const int r = static_cast<int>(taps.size() / 2);
  const std::uint64_t nx = static_cast<std::uint64_t>(dims.x), nxy = nx * static_cast<std::uint64_t>(dims.y);
  const int threads = threadCount(options);
  // x: contiguous rows.
  parallelRanges(dims.z, threads, [&](int z0, int z1) {
    std::vector<float> scratch;
    for (int z = z0; z < z1; ++z) {
      for (int y = 0; y < dims.y; ++y) convolveLine(grid + z * nxy + static_cast<std::uint64_t>(y) * nx, dims.x, 1, taps, scratch);
    }
  });
  report(options, "convolve x", 1.0);
  // y and z: whole rows of x at a time, so the inner loop runs over contiguous memory and vectorises.
  const auto rowPass = [&](int count, int n, std::uint64_t outerStride, std::uint64_t lineStride, const char* stage) {
    parallelRanges(count, threads, [&](int o0, int o1) {
      std::vector<float> padded;
      for (int o = o0; o < o1; ++o) {
        float* base = grid + static_cast<std::uint64_t>(o) * outerStride;
        padded.assign(static_cast<std::size_t>(n + 2 * r) * nx, 0.f);
        for (int i = 0; i < n; ++i) {
          std::copy_n(base + static_cast<std::uint64_t>(i) * lineStride, nx, padded.data() + (static_cast<std::size_t>(i + r)) * nx);
        }
        for (int i = 0; i < n; ++i) {
          float* out = base + static_cast<std::uint64_t>(i) * lineStride;
          std::fill_n(out, nx, 0.f);
          for (std::size_t k = 0; k < taps.size(); ++k) {
            const float w = taps[k];
            const float* src = padded.data() + (static_cast<std::size_t>(i) + k) * nx;
            for (std::uint64_t x = 0; x < nx; ++x) out[x] += w * src[x];
          }
        }
      }
    });
    report(options, stage, 1.0);
  };
  rowPass(dims.z, dims.y, nxy, nx, "convolve y");
  rowPass(dims.y, dims.z, nx, nxy, "convolve z");
}

void splatSamples(const std::vector<Sample>& samples, Vec3i dims, float* grid, const RasterOptions& options) {
  const int r = tapRadius(options.radiusVoxels);
  const std::uint64_t nx = static_cast<std::uint64_t>(dims.x), nxy = nx * static_cast<std::uint64_t>(dims.y);
  const int threads = threadCount(options);
  // Each thread owns a slab of z, so no two threads write the same voxel; a sample is visited by every slab it touches.
  parallelRanges(dims.z, threads, [&](int zBegin, int zEnd) {
    std::size_t done = 0;
    for (const Sample& s : samples) {
      ++done;
      const int cz = static_cast<int>(std::lround(s.z));
      if (cz + r < zBegin || cz - r >= zEnd) continue;
      const int cx = static_cast<int>(std::lround(s.x)), cy = static_cast<int>(std::lround(s.y));
      const std::vector<float> wx = gaussianTaps(options.radiusVoxels, s.x - static_cast<float>(cx));
      const std::vector<float> wy = gaussianTaps(options.radiusVoxels, s.y - static_cast<float>(cy));
      const std::vector<float> wz = gaussianTaps(options.radiusVoxels, s.z - static_cast<float>(cz));
      for (int dz = -r; dz <= r; ++dz) {
        const int z = cz + dz;
        if (z < zBegin || z >= zEnd || z < 0 || z >= dims.z) continue;
        const float wzv = s.weight * wz[static_cast<std::size_t>(dz + r)];
        for (int dy = -r; dy <= r; ++dy) {
          const int y = cy + dy;
          if (y < 0 || y >= dims.y) continue;
          const float wzy = wzv * wy[static_cast<std::size_t>(dy + r)];
          float* row = grid + static_cast<std::uint64_t>(z) * nxy + static_cast<std::uint64_t>(y) * nx;
          for (int dx = -r; dx <= r; ++dx) {
            const int x = cx + dx;
            if (x < 0 || x >= dims.x) continue;
            row[x] += wzy * wx[static_cast<std::size_t>(dx + r)];
          }
        }
      }
      if (zBegin == 0 && (done & 0xFFFFF) == 0) report(options, "splat", static_cast<double>(done) / static_cast<double>(samples.size()));
    }
  });
  report(options, "splat", 1.0);
}

}  // namespace

// Keeps the sub-voxel position that nearest-voxel binning would lose. Threads own slabs of z (a sample touches z0
// and z0 + 1), so no two threads add to the same voxel.
void binSamples(const std::vector<Sample>& samples, Vec3i dims, std::uint64_t rowPitch, std::uint64_t slicePitch,
                float* grid, const RasterOptions& options) {
  parallelRanges(dims.z, threadCount(options), [&](int zBegin, int zEnd) {
    std::size_t done = 0;
    for (const Sample& s : samples) {
      ++done;
      const float fz0 = std::floor(s.z);
      const int z0 = static_cast<int>(fz0);
      if (z0 + 1 < zBegin || z0 >= zEnd) continue;
      const float fx0 = std::floor(s.x), fy0 = std::floor(s.y);
      const int x0 = static_cast<int>(fx0), y0 = static_cast<int>(fy0);
      const float fx = s.x - fx0, fy = s.y - fy0, fz = s.z - fz0;
      const float wx[2] = {1.f - fx, fx}, wy[2] = {1.f - fy, fy}, wz[2] = {1.f - fz, fz};
      for (int dz = 0; dz < 2; ++dz) {
        const int z = z0 + dz;
        if (z < zBegin || z >= zEnd || z < 0 || z >= dims.z) continue;
        for (int dy = 0; dy < 2; ++dy) {
          const int y = y0 + dy;
          if (y < 0 || y >= dims.y) continue;
          float* row = grid + static_cast<std::uint64_t>(z) * slicePitch + static_cast<std::uint64_t>(y) * rowPitch;
          const float w = s.weight * wy[dy] * wz[dz];
          for (int dx = 0; dx < 2; ++dx) {
            const int x = x0 + dx;
            if (x < 0 || x >= dims.x) continue;
            row[x] += w * wx[dx];
          }
        }
      }
      if (zBegin == 0 && (done & 0xFFFFF) == 0) {
        report(options, "accumulate", static_cast<double>(done) / static_cast<double>(samples.size()));
      }
    }
  });
  report(options, "accumulate", 1.0);
}

const char* rasterMethodName(RasterMethod method) {
  switch (method) {
    case RasterMethod::kAuto: return "auto";
    case RasterMethod::kSplat: return "splat";
    case RasterMethod::kSeparable: return "separable";
    case RasterMethod::kFft: return "fft";
  }
  return "?";
}

const char* rasterDeviceName(RasterDevice device) {
  switch (device) {
    case RasterDevice::kAuto: return "auto";
    case RasterDevice::kCpu: return "cpu";
    case RasterDevice::kCuda: return "cuda";
  }
  return "?";
}

std::string Projection::describe() const {
  std::ostringstream out;
  out.precision(12);
  if (!geographic) {
    out << "none (input in millimetres)";
  } else {
    out << "equirectangular center_lat_deg=" << centerLatDeg << " center_lon_deg=" << centerLonDeg
        << " earth_radius_m=" << earthRadiusM << " mm_per_m=" << mmPerMetre << " altitude_scale=" << altitudeScale
        << " axes=east,north,up";
  }
  return out.str();
}

std::vector<float> gaussianTaps(double radiusVoxels, double shift) {
  const int r = tapRadius(radiusVoxels);
  const double sigma = radiusVoxels / kSigmaPerRadius;
  std::vector<float> taps(static_cast<std::size_t>(2 * r + 1));
  double sum = 0;
  std::vector<double> w(taps.size());
  for (int i = -r; i <= r; ++i) {
    const double d = i - shift;
    w[static_cast<std::size_t>(i + r)] = std::exp(-d * d / (2 * sigma * sigma));
    sum += w[static_cast<std::size_t>(i + r)];
  }
  for (std::size_t i = 0; i < taps.size(); ++i) taps[i] = static_cast<float>(w[i] / sum);
  return taps;
}

RasterMethod chooseMethod(std::uint64_t samples, Vec3i grid, double radiusVoxels, const VolumeLimits& limits,
                          const RasterCostModel& model) {
  const double width = 2 * std::floor(radiusVoxels) + 1;
  const double n = static_cast<double>(samples);
  const double splatCost = n * width * width * width * model.splatPerTapNs;
  const double voxels = static_cast<double>(grid.x) * grid.y * grid.z;
  const double binCost = n * model.binPerSampleNs;
  const double separableCost = binCost + voxels * 3 * (model.separablePassPerVoxelNs + width * model.separableTapPerVoxelNs);
  const FftLayout layout = fftLayout(grid, radiusVoxels);
  const double padded = static_cast<double>(layout.padded.x) * layout.padded.y * layout.padded.z;
  const double fftCost = binCost + padded * std::log2(std::max(padded, 2.0)) * model.fftPerVoxelLog2Ns;
  const bool fftFits = fftWorkBytes(grid, radiusVoxels) <= limits.maxBytes;
  if (fftFits && fftCost < separableCost && fftCost < splatCost) return RasterMethod::kFft;
  return splatCost < separableCost ? RasterMethod::kSplat : RasterMethod::kSeparable;
}

GridGeometry fitGrid(const std::vector<Polyline>& lines, const RasterOptions& options) {
  checkLines(lines);
  checkOptions(options);
  double lo[3] = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
                  std::numeric_limits<double>::max()};
  double hi[3] = {-lo[0], -lo[1], -lo[2]};
  for (const Polyline& line : lines) {
    for (const PointMm& p : line.points) {
      const double c[3] = {p.x, p.y, p.z};
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], c[a]);
        hi[a] = std::max(hi[a], c[a]);
      }
    }
  }
  GridGeometry g;
  g.dims = options.grid;
  const int dims[3] = {options.grid.x, options.grid.y, options.grid.z};
  const double pad = std::floor(options.radiusVoxels) + 1;
  for (int a = 0; a < 3; ++a) {
    const double inner = dims[a] - 2 * pad - 1;
    if (inner < 1) {
      throw RasterError("grid axis " + std::to_string(a) + " (" + std::to_string(dims[a]) +
                        " voxels) is too small for kernel radius " + std::to_string(options.radiusVoxels));
    }
    // A flat axis (all points in one plane) still gets a box: one millimetre per voxel.
    const double extent = hi[a] - lo[a];
    g.spacingMm[a] = extent > 0 ? extent / inner : 1.0;
    // Voxel centre i is at origin + (i + 0.5) spacing; the lowest point lands on voxel centre `pad`.
    g.originMm[a] = lo[a] - (pad + 0.5) * g.spacingMm[a];
  }
  return g;
}

std::vector<Sample> resamplePolylines(const std::vector<Polyline>& lines, const GridGeometry& geometry,
                                      const RasterOptions& options) {
  const double maxStep = options.radiusVoxels / 2;
  std::vector<Sample> samples;
  std::size_t inputPoints = 0;
  for (const Polyline& line : lines) inputPoints += line.points.size();
  samples.reserve(inputPoints);  // exact when the input is already dense enough
  std::vector<double> pieceAfter;
  const auto toVoxel = [&](const PointMm& p) {
    return std::array<double, 3>{(p.x - geometry.originMm[0]) / geometry.spacingMm[0] - 0.5,
                                 (p.y - geometry.originMm[1]) / geometry.spacingMm[1] - 0.5,
                                 (p.z - geometry.originMm[2]) / geometry.spacingMm[2] - 0.5};
  };
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const Polyline& line = lines[li];
    const std::size_t first = samples.size();
    const auto push = [&](const std::array<double, 3>& v, double weight) {
      samples.push_back(Sample{static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2]),
                               static_cast<float>(weight)});
    };
    // pieceAfter[j]: length (mm) of the piece that starts at sample j; a sample's length weight is half the
    // pieces on either side (trapezoid rule), so the weights of a track sum to its length.
    pieceAfter.clear();
    for (std::size_t i = 0; i + 1 < line.points.size(); ++i) {
      const PointMm& a = line.points[i];
      const PointMm& b = line.points[i + 1];
      const auto va = toVoxel(a), vb = toVoxel(b);
      const double lenVox = std::sqrt((vb[0] - va[0]) * (vb[0] - va[0]) + (vb[1] - va[1]) * (vb[1] - va[1]) +
                                      (vb[2] - va[2]) * (vb[2] - va[2]));
      const double lenMm = std::sqrt((b.x - a.x) * (b.x - a.x) + (b.y - a.y) * (b.y - a.y) + (b.z - a.z) * (b.z - a.z));
      // n pieces of length lenVox / n < maxStep.
      const double pieces = std::floor(lenVox / maxStep) + 1;
      if (pieces > 1e9) throw RasterError("track '" + line.id + "' has a segment far longer than the grid");
      const auto n = static_cast<std::uint64_t>(pieces);
      for (std::uint64_t k = 0; k < n; ++k) {
        const double t = static_cast<double>(k) / pieces;
        push({va[0] + t * (vb[0] - va[0]), va[1] + t * (vb[1] - va[1]), va[2] + t * (vb[2] - va[2])}, 1.0);
        pieceAfter.push_back(lenMm / pieces);
      }
    }
    push(toVoxel(line.points.back()), 1.0);
    pieceAfter.push_back(0.0);
    if (options.weight != RasterWeight::kPoint) {
      for (std::size_t j = 0; j < pieceAfter.size(); ++j) {
        const double before = j > 0 ? pieceAfter[j - 1] : 0.0;
        samples[first + j].weight = static_cast<float>((before + pieceAfter[j]) / 2);
      }
    }
    if (options.weight == RasterWeight::kTrack) {
      double sum = 0;
      for (std::size_t s = first; s < samples.size(); ++s) sum += samples[s].weight;
      const std::size_t count = samples.size() - first;
      for (std::size_t s = first; s < samples.size(); ++s) {
        // A track of zero length (all points equal) shares its unit weight equally.
        samples[s].weight = sum > 0 ? static_cast<float>(samples[s].weight / sum) : static_cast<float>(1.0 / static_cast<double>(count));
      }
    }
    if ((li & 0xFFF) == 0) report(options, "resample", static_cast<double>(li) / static_cast<double>(lines.size()));
  }
  report(options, "resample", 1.0);
  return samples;
}

RasterResult rasterize(const std::vector<Polyline>& lines, const RasterOptions& options) {
  const GridGeometry geometry = fitGrid(lines, options);
  return rasterize(lines, geometry, options);
}

RasterResult rasterize(const std::vector<Polyline>& lines, const GridGeometry& geometry, const RasterOptions& options) {
  checkLines(lines);
  checkOptions(options);
  // The float working grid is the big allocation: check it before anything else is spent.
  try {
    checkedVolumeBytes(VoxelType::kFloat32, geometry.dims, options.limits, "density grid");
  } catch (const VolumeError& e) {
    throw RasterError(std::string("grid too large: ") + e.what());
  }
  for (const double s : geometry.spacingMm) {
    if (!(s > 0) || s > kMaxVoxelSpacingMm) {
      throw RasterError("voxel spacing " + std::to_string(s) + " mm is outside (0, " + std::to_string(kMaxVoxelSpacingMm) +
                        "] mm: project large geographic input in a coarser unit (metres)");
    }
  }
  const RasterDevice device = resolveDevice(options.device);
  if (device == RasterDevice::kCuda && options.method == RasterMethod::kSplat) {
    throw RasterError("splatting runs on the CPU only: use --device cpu, or --method separable|fft|auto on cuda");
  }
  if (options.method == RasterMethod::kFft) checkFftMemory(geometry.dims, options.radiusVoxels, options.limits);
  const std::vector<Sample> samples = resamplePolylines(lines, geometry, options);
  RasterResult result;
  result.geometry = geometry;
  result.sampleCount = samples.size();
  result.deviceUsed = device;
  for (const Sample& s : samples) result.totalMass += s.weight;
  const Vec3f spacing{static_cast<float>(geometry.spacingMm[0]), static_cast<float>(geometry.spacingMm[1]),
                      static_cast<float>(geometry.spacingMm[2])};
  const int mode = options.normalize == RasterNormalize::kNone ? 0 : options.normalize == RasterNormalize::kLinear ? 1 : 2;

#if defined(UNVEIL_HAVE_CUDA)
  if (device == RasterDevice::kCuda) {
    result.methodUsed = options.method == RasterMethod::kAuto ? cuda::kDeviceDefaultMethod : options.method;
    if (result.methodUsed == RasterMethod::kFft) checkFftMemory(geometry.dims, options.radiusVoxels, options.limits);
    cuda::DeviceDensity out = cuda::rasterizeOnDevice(samples, geometry.dims, spacing, options, result.methodUsed);
    result.volume = std::move(out.volume);
    result.rawMax = out.rawMax;
  }
#endif
  if (device == RasterDevice::kCpu) {
    result.methodUsed = options.method == RasterMethod::kAuto
                            ? chooseMethod(samples.size(), geometry.dims, options.radiusVoxels, options.limits)
                            : options.method;
    Volume density(VoxelType::kFloat32, geometry.dims, spacing, options.limits);
    float* grid = density.voxels<float>();
    if (result.methodUsed == RasterMethod::kSplat) {
      splatSamples(samples, geometry.dims, grid, options);
    } else if (result.methodUsed == RasterMethod::kFft) {
      fftConvolveSamples(samples, geometry.dims, grid, options);
    } else {
      binSamples(samples, geometry.dims, static_cast<std::uint64_t>(geometry.dims.x),
                 static_cast<std::uint64_t>(geometry.dims.x) * static_cast<std::uint64_t>(geometry.dims.y), grid, options);
      separableConvolve(grid, geometry.dims, options);
    }
    const std::uint64_t n = density.voxelCount();
    float maxValue = 0;
    for (std::uint64_t i = 0; i < n; ++i) maxValue = std::max(maxValue, grid[i]);
    result.rawMax = maxValue;
    const float floorValue = static_cast<float>(kLogFloorFraction) * maxValue;
    if (options.type == VoxelType::kFloat32) {
      for (std::uint64_t i = 0; i < n; ++i) grid[i] = normalizedDensity(grid[i], maxValue, mode, floorValue);
      density.setValueRange(0.f, mode != 0 ? 1.f : (maxValue > 0 ? maxValue : 1.f));
      result.volume = std::move(density);
    } else {
      Volume out(VoxelType::kUint16, geometry.dims, density.spacingMm(), options.limits);
      auto* dst = out.voxels<std::uint16_t>();
      for (std::uint64_t i = 0; i < n; ++i) {
        dst[i] = static_cast<std::uint16_t>(std::lround(normalizedDensity(grid[i], maxValue, mode, floorValue) * 65535.f));
      }
      out.setValueRange(0.f, 65535.f);
      result.volume = std::move(out);
    }
  }
  result.volume.name = "density";
  result.volume.provenance.format = "rasterized";
  result.volume.provenance.originalType = "float32";
  return result;
}

}  // namespace unveil::vector
