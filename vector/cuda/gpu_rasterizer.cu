// CUDA rasterisation: samples binned with atomics into a device grid, Gaussian by separable passes or cuFFT,
// maximum and normalisation on the device, one download of the finished volume.
#include "vector/cuda/gpu_rasterizer.h"

#include <cuda_runtime.h>
#include <cufft.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

#include "render/cuda/cuda_check.h"
#include "vector/density_normalize.h"
#include "vector/fft_convolve.h"

namespace unveil::vector::cuda {

namespace {

constexpr int kMaxTaps = 129;  // radius <= 64 voxels (checked by the rasteriser's options)
constexpr int kBlockX = 128;
__constant__ float cTaps[kMaxTaps];

template <typename T>
class DeviceArray {
 public:
  explicit DeviceArray(std::uint64_t count) : count_(count) {
    UNVEIL_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&data_), count * sizeof(T)));
  }
  ~DeviceArray() { cudaFree(data_); }
  DeviceArray(const DeviceArray&) = delete;
  DeviceArray& operator=(const DeviceArray&) = delete;
  T* get() const { return data_; }
  std::uint64_t bytes() const { return count_ * sizeof(T); }

 private:
  T* data_ = nullptr;
  std::uint64_t count_ = 0;
};

class FftPlan {
 public:
  FftPlan(Vec3i n, cufftType type) {
    const cufftResult status = cufftPlan3d(&plan_, n.z, n.y, n.x, type);
    if (status != CUFFT_SUCCESS) throw RasterError("cuFFT could not plan the transform (error " + std::to_string(status) + ")");
  }
  ~FftPlan() { cufftDestroy(plan_); }
  FftPlan(const FftPlan&) = delete;
  FftPlan& operator=(const FftPlan&) = delete;
  cufftHandle get() const { return plan_; }

 private:
  cufftHandle plan_ = 0;
};

void checkFft(cufftResult status, const char* what) {
  if (status != CUFFT_SUCCESS) throw RasterError(std::string("cuFFT ") + what + " failed (error " + std::to_string(status) + ")");
}

struct Pitch {
  std::uint64_t row, slice;
};

__global__ void binKernel(const Sample* samples, std::uint64_t count, float* grid, int nx, int ny, int nz, Pitch pitch) {
  const std::uint64_t i = static_cast<std::uint64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i >= count) return;
  const Sample s = samples[i];
  const float fx0 = floorf(s.x), fy0 = floorf(s.y), fz0 = floorf(s.z);
  const int x0 = static_cast<int>(fx0), y0 = static_cast<int>(fy0), z0 = static_cast<int>(fz0);
  const float fx = s.x - fx0, fy = s.y - fy0, fz = s.z - fz0;
  const float wx[2] = {1.f - fx, fx}, wy[2] = {1.f - fy, fy}, wz[2] = {1.f - fz, fz};
  for (int dz = 0; dz < 2; ++dz) {
    const int z = z0 + dz;
    if (z < 0 || z >= nz) continue;
    for (int dy = 0; dy < 2; ++dy) {
      const int y = y0 + dy;
      if (y < 0 || y >= ny) continue;
      const float w = s.weight * wy[dy] * wz[dz];
      float* row = grid + static_cast<std::uint64_t>(z) * pitch.slice + static_cast<std::uint64_t>(y) * pitch.row;
      for (int dx = 0; dx < 2; ++dx) {
        const int x = x0 + dx;
        if (x < 0 || x >= nx) continue;
        atomicAdd(row + x, w * wx[dx]);
      }
    }
  }
}

// One output voxel per thread; the taps along `axis` (0 x, 1 y, 2 z), zero outside the grid. Neighbouring
// threads read neighbouring x, so every pass reads coalesced rows.
__global__ void convolveKernel(const float* in, float* out, int nx, int ny, int nz, int axis, int r) {
  const int x = static_cast<int>(blockIdx.x) * blockDim.x + threadIdx.x;
  const int y = static_cast<int>(blockIdx.y), z = static_cast<int>(blockIdx.z);
  if (x >= nx) return;
  const std::uint64_t sx = 1, sy = static_cast<std::uint64_t>(nx), sz = sy * static_cast<std::uint64_t>(ny);
  const std::uint64_t index = static_cast<std::uint64_t>(z) * sz + static_cast<std::uint64_t>(y) * sy + x;
  const int coord = axis == 0 ? x : axis == 1 ? y : z;
  const int n = axis == 0 ? nx : axis == 1 ? ny : nz;
  const std::uint64_t stride = axis == 0 ? sx : axis == 1 ? sy : sz;
  float sum = 0.f;
  const int lo = max(-r, -coord), hi = min(r, n - 1 - coord);
  for (int k = lo; k <= hi; ++k) {
    sum += cTaps[k + r] * in[static_cast<std::int64_t>(index) + static_cast<std::int64_t>(k) * static_cast<std::int64_t>(stride)];
  }
  out[index] = sum;
}

__global__ void spectrumKernel(cufftComplex* data, int cx, int ny, int nz, const float* sx, const float* sy,
                               const float* sz, float scale) {
  const int x = static_cast<int>(blockIdx.x) * blockDim.x + threadIdx.x;
  const int y = static_cast<int>(blockIdx.y), z = static_cast<int>(blockIdx.z);
  if (x >= cx) return;
  const float w = scale * sx[x] * sy[y] * sz[z];
  cufftComplex& c = data[(static_cast<std::uint64_t>(z) * ny + y) * cx + x];
  c.x *= w;
  c.y *= w;
}

// Non-negative floats order like their bit patterns, so atomicMax on the bits finds the float maximum.
__global__ void maxKernel(const float* grid, int nx, Pitch pitch, unsigned int* result) {
  const int x = static_cast<int>(blockIdx.x) * blockDim.x + threadIdx.x;
  float v = 0.f;
  if (x < nx) {
    v = fmaxf(grid[static_cast<std::uint64_t>(blockIdx.z) * pitch.slice + static_cast<std::uint64_t>(blockIdx.y) * pitch.row + x], 0.f);
  }
  for (int offset = 16; offset > 0; offset /= 2) v = fmaxf(v, __shfl_down_sync(0xffffffffu, v, offset));
  if ((threadIdx.x & 31) == 0) atomicMax(result, __float_as_uint(v));
}

template <typename Out>
__global__ void normalizeKernel(const float* grid, int nx, int ny, Pitch pitch, Out* out, float maxValue, int mode,
                                float floorValue, float outScale) {
  const int x = static_cast<int>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (x >= nx) return;
  const std::uint64_t y = blockIdx.y, z = blockIdx.z;
  const float v = normalizedDensity(grid[z * pitch.slice + y * pitch.row + x], maxValue, mode, floorValue);
  const std::uint64_t dense = (z * static_cast<std::uint64_t>(ny) + y) * static_cast<std::uint64_t>(nx) + x;
  if constexpr (sizeof(Out) == sizeof(float)) {
    out[dense] = v;
  } else {
    out[dense] = static_cast<Out>(__float2uint_rn(v * outScale));
  }
}

dim3 voxelGrid(int nx, int ny, int nz) {
  return dim3(static_cast<unsigned>((nx + kBlockX - 1) / kBlockX), static_cast<unsigned>(ny), static_cast<unsigned>(nz));
}

void stage(const RasterOptions& options, const char* name) {
  UNVEIL_CUDA_CHECK(cudaDeviceSynchronize());
  if (options.progress) options.progress(name, 1.0);
}

void checkDeviceMemory(std::uint64_t need) {
  std::size_t freeBytes = 0, totalBytes = 0;
  UNVEIL_CUDA_CHECK(cudaMemGetInfo(&freeBytes, &totalBytes));
  if (need > freeBytes) {
    char text[160];
    std::snprintf(text, sizeof text, "the device has %.2f GiB free, the rasterisation needs %.2f GiB: use a smaller grid or --device cpu",
                  static_cast<double>(freeBytes) / (1ull << 30), static_cast<double>(need) / (1ull << 30));
    throw RasterError(text);
  }
}

}  // namespace

bool deviceAvailable(std::string* why) {
  int count = 0;
  const cudaError_t status = cudaGetDeviceCount(&count);
  if (status != cudaSuccess || count == 0) {
    if (why) *why = status != cudaSuccess ? std::string("no CUDA device: ") + cudaGetErrorString(status) : "no CUDA device";
    cudaGetLastError();  // clear the sticky error of a missing driver
    return false;
  }
  return true;
}

DeviceDensity rasterizeOnDevice(const std::vector<Sample>& samples, Vec3i dims, Vec3f spacingMm,
                                const RasterOptions& options, RasterMethod method) {
  if (method != RasterMethod::kSeparable && method != RasterMethod::kFft) {
    throw RasterError(std::string("method ") + rasterMethodName(method) + " does not run on the device");
  }
  const std::uint64_t voxels = static_cast<std::uint64_t>(dims.x) * static_cast<std::uint64_t>(dims.y) *
                               static_cast<std::uint64_t>(dims.z);
  const std::uint64_t outBytes = voxels * (options.type == VoxelType::kFloat32 ? 4 : 2);
  const FftLayout layout = fftLayout(dims, options.radiusVoxels);
  const std::uint64_t sampleBytes = samples.size() * sizeof(Sample);
  // Separable: grid + ping-pong grid (the second also holds the output). FFT: padded buffer, output, and cuFFT's
  // work area of about one buffer.
  const std::uint64_t need = sampleBytes + (method == RasterMethod::kSeparable ? 2 * voxels * 4
                                                                              : 2 * layout.bufferBytes() + outBytes);
  checkDeviceMemory(need);

  DeviceDensity result;
  result.volume = Volume(options.type, dims, spacingMm, options.limits);
  const std::vector<float> taps = gaussianTaps(options.radiusVoxels);
  const int r = static_cast<int>(taps.size() / 2);

  float* density = nullptr;
  Pitch pitch{};
  std::unique_ptr<DeviceArray<float>> grid, spare;
  {
    DeviceArray<Sample> deviceSamples(std::max<std::uint64_t>(1, samples.size()));
    UNVEIL_CUDA_CHECK(cudaMemcpy(deviceSamples.get(), samples.data(), sampleBytes, cudaMemcpyHostToDevice));
    stage(options, "upload");
    if (method == RasterMethod::kSeparable) {
      grid = std::make_unique<DeviceArray<float>>(voxels);
      spare = std::make_unique<DeviceArray<float>>(voxels);
      pitch = {static_cast<std::uint64_t>(dims.x), static_cast<std::uint64_t>(dims.x) * static_cast<std::uint64_t>(dims.y)};
    } else {
      grid = std::make_unique<DeviceArray<float>>(layout.bufferFloats());
      pitch = {layout.realRowPitch(), layout.realSlicePitch()};
    }
    UNVEIL_CUDA_CHECK(cudaMemset(grid->get(), 0, grid->bytes()));
    if (!samples.empty()) {
      const unsigned blocks = static_cast<unsigned>((samples.size() + 255) / 256);
      binKernel<<<blocks, 256>>>(deviceSamples.get(), samples.size(), grid->get(), dims.x, dims.y, dims.z, pitch);
      UNVEIL_CUDA_CHECK(cudaGetLastError());
    }
    stage(options, "accumulate");
  }

  if (method == RasterMethod::kSeparable) {
    UNVEIL_CUDA_CHECK(cudaMemcpyToSymbol(cTaps, taps.data(), taps.size() * sizeof(float)));
    const dim3 blocks = voxelGrid(dims.x, dims.y, dims.z);
    convolveKernel<<<blocks, kBlockX>>>(grid->get(), spare->get(), dims.x, dims.y, dims.z, 0, r);
    convolveKernel<<<blocks, kBlockX>>>(spare->get(), grid->get(), dims.x, dims.y, dims.z, 1, r);
    convolveKernel<<<blocks, kBlockX>>>(grid->get(), spare->get(), dims.x, dims.y, dims.z, 2, r);
    UNVEIL_CUDA_CHECK(cudaGetLastError());
    density = spare->get();
    stage(options, "convolve");
  } else {
    const Vec3i n = layout.padded;
    auto* spectrum = reinterpret_cast<cufftComplex*>(grid->get());
    {
      FftPlan forward(n, CUFFT_R2C);
      checkFft(cufftExecR2C(forward.get(), grid->get(), spectrum), "forward transform");
      stage(options, "fft forward");
    }
    const std::vector<float> sx = tapSpectrum(taps, n.x, layout.complexX);
    const std::vector<float> sy = tapSpectrum(taps, n.y, n.y);
    const std::vector<float> sz = tapSpectrum(taps, n.z, n.z);
    DeviceArray<float> dsx(sx.size()), dsy(sy.size()), dsz(sz.size());
    UNVEIL_CUDA_CHECK(cudaMemcpy(dsx.get(), sx.data(), dsx.bytes(), cudaMemcpyHostToDevice));
    UNVEIL_CUDA_CHECK(cudaMemcpy(dsy.get(), sy.data(), dsy.bytes(), cudaMemcpyHostToDevice));
    UNVEIL_CUDA_CHECK(cudaMemcpy(dsz.get(), sz.data(), dsz.bytes(), cudaMemcpyHostToDevice));
    const float scale = static_cast<float>(1.0 / (static_cast<double>(n.x) * n.y * n.z));
    spectrumKernel<<<voxelGrid(layout.complexX, n.y, n.z), kBlockX>>>(spectrum, layout.complexX, n.y, n.z, dsx.get(),
                                                                      dsy.get(), dsz.get(), scale);
    UNVEIL_CUDA_CHECK(cudaGetLastError());
    {
      FftPlan backward(n, CUFFT_C2R);
      checkFft(cufftExecC2R(backward.get(), spectrum, grid->get()), "inverse transform");
    }
    density = grid->get();
    stage(options, "fft inverse");
  }

  DeviceArray<unsigned int> maxBits(1);
  UNVEIL_CUDA_CHECK(cudaMemset(maxBits.get(), 0, sizeof(unsigned int)));
  const dim3 blocks = voxelGrid(dims.x, dims.y, dims.z);
  maxKernel<<<blocks, kBlockX>>>(density, dims.x, pitch, maxBits.get());
  UNVEIL_CUDA_CHECK(cudaGetLastError());
  unsigned int bits = 0;
  UNVEIL_CUDA_CHECK(cudaMemcpy(&bits, maxBits.get(), sizeof bits, cudaMemcpyDeviceToHost));
  float maxValue = 0.f;
  std::memcpy(&maxValue, &bits, sizeof maxValue);
  result.rawMax = maxValue;

  const int mode = options.normalize == RasterNormalize::kNone ? 0 : options.normalize == RasterNormalize::kLinear ? 1 : 2;
  const float floorValue = static_cast<float>(kLogFloorFraction) * maxValue;
  // The separable path's first grid is free again and dense: the output goes there; the FFT path needs its own.
  std::unique_ptr<DeviceArray<float>> fftOut;
  void* out = nullptr;
  if (method == RasterMethod::kSeparable) {
    out = grid->get();
  } else {
    fftOut = std::make_unique<DeviceArray<float>>((outBytes + 3) / 4);
    out = fftOut->get();
  }
  if (options.type == VoxelType::kFloat32) {
    normalizeKernel<float><<<blocks, kBlockX>>>(density, dims.x, dims.y, pitch, static_cast<float*>(out), maxValue,
                                                mode, floorValue, 1.f);
  } else {
    normalizeKernel<std::uint16_t><<<blocks, kBlockX>>>(density, dims.x, dims.y, pitch,
                                                        static_cast<std::uint16_t*>(out), maxValue, mode, floorValue,
                                                        65535.f);
  }
  UNVEIL_CUDA_CHECK(cudaGetLastError());
  stage(options, "normalise");
  UNVEIL_CUDA_CHECK(cudaMemcpy(result.volume.voxels<std::uint8_t>(), out, outBytes, cudaMemcpyDeviceToHost));
  stage(options, "download");
  if (options.type == VoxelType::kFloat32) {
    result.volume.setValueRange(0.f, mode != 0 ? 1.f : (maxValue > 0 ? maxValue : 1.f));
  } else {
    result.volume.setValueRange(0.f, 65535.f);
  }
  return result;
}

}  // namespace unveil::vector::cuda
