// CUDA compositing of a projected threat: one thread per voxel of the threat's box, the same per-voxel rule as
// the CPU (composite_voxel.h), so the result is identical bit for bit.
#include <cuda_runtime.h>

#include <chrono>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "render/cuda/cuda_check.h"
#include "render/tip/composite_voxel.h"
#include "render/tip/tip_composite.h"
#include "render/tip/tip_composite_cuda.h"

namespace unveil {

namespace {

// The threat's box in the bag's grid, passed by value.
struct DeviceBox {
  int originX, originY, originZ;
  int sizeX, sizeY, sizeZ;
  int dimX, dimY;
};

constexpr int kBlockX = 32;
constexpr int kBlockY = 8;

template <typename T>
__global__ void compositeKernel(T* bag, const std::uint32_t* integers, const float* values,
                                const std::uint8_t* coverage, DeviceBox box) {
  const int x = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
  const int y = static_cast<int>(blockIdx.y * blockDim.y + threadIdx.y);
  const int z = static_cast<int>(blockIdx.z);
  if (x >= box.sizeX || y >= box.sizeY) return;
  const std::uint64_t i = (static_cast<std::uint64_t>(z) * box.sizeY + y) * box.sizeX + x;
  const unsigned c = coverage[i];
  if (c == 0u) return;
  const std::uint64_t j = (static_cast<std::uint64_t>(box.originZ + z) * box.dimY + (box.originY + y)) * box.dimX +
                          (box.originX + x);
  if constexpr (std::is_same_v<T, float>) {
    bag[j] = compositeFloat(bag[j], values[i], c);
  } else {
    bag[j] = static_cast<T>(compositeUnsigned(bag[j], integers[i], c));
  }
}

class DeviceBuffer {
 public:
  explicit DeviceBuffer(std::size_t bytes) {
    if (bytes > 0) UNVEIL_CUDA_CHECK(cudaMalloc(&ptr_, bytes));
  }
  ~DeviceBuffer() {
    if (ptr_) cudaFree(ptr_);
  }
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;
  void* get() const { return ptr_; }

 private:
  void* ptr_ = nullptr;
};

double msSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

bool tipCudaAvailable() {
  int count = 0;
  return cudaGetDeviceCount(&count) == cudaSuccess && count > 0;
}

void compositeThreatOnDevice(void* deviceVoxels, const Projection& p, void* streamHandle, TipCudaTiming* timing) {
  const Vec3i o = p.originVoxel, n = p.sizeVoxels, d = p.bagDims;
  if (p.values.size() != p.voxelCount() || p.coverage.size() != p.voxelCount() || o.x < 0 || o.y < 0 || o.z < 0 ||
      n.x < 0 || n.y < 0 || n.z < 0 || o.x + n.x > d.x || o.y + n.y > d.y || o.z + n.z > d.z) {
    throw TipError("the projection of '" + p.threatName + "' does not match its box or leaves its bag's grid");
  }
  if (p.voxelCount() == 0) return;
  const auto start = std::chrono::steady_clock::now();
  cudaStream_t stream = static_cast<cudaStream_t>(streamHandle);
  const std::vector<std::uint32_t> integers = projectionIntegerValues(p);
  const bool isFloat = p.bagType == VoxelType::kFloat32;
  const std::size_t count = static_cast<std::size_t>(p.voxelCount());
  DeviceBuffer coverage(count);
  DeviceBuffer values(isFloat ? count * sizeof(float) : count * sizeof(std::uint32_t));
  UNVEIL_CUDA_CHECK(cudaMemcpyAsync(coverage.get(), p.coverage.data(), count, cudaMemcpyHostToDevice, stream));
  if (isFloat) {
    UNVEIL_CUDA_CHECK(cudaMemcpyAsync(values.get(), p.values.data(), count * sizeof(float), cudaMemcpyHostToDevice, stream));
  } else {
    UNVEIL_CUDA_CHECK(cudaMemcpyAsync(values.get(), integers.data(), count * sizeof(std::uint32_t), cudaMemcpyHostToDevice, stream));
  }
  const DeviceBox box{p.originVoxel.x, p.originVoxel.y, p.originVoxel.z, p.sizeVoxels.x,
                      p.sizeVoxels.y,  p.sizeVoxels.z,  p.bagDims.x,    p.bagDims.y};
  const dim3 block(kBlockX, kBlockY, 1);
  const dim3 grid(static_cast<unsigned>((p.sizeVoxels.x + kBlockX - 1) / kBlockX),
                  static_cast<unsigned>((p.sizeVoxels.y + kBlockY - 1) / kBlockY), static_cast<unsigned>(p.sizeVoxels.z));
  const auto* cov = static_cast<const std::uint8_t*>(coverage.get());
  switch (p.bagType) {
    case VoxelType::kUint8:
      compositeKernel<<<grid, block, 0, stream>>>(static_cast<std::uint8_t*>(deviceVoxels),
                                                  static_cast<const std::uint32_t*>(values.get()), nullptr, cov, box);
      break;
    case VoxelType::kUint16:
      compositeKernel<<<grid, block, 0, stream>>>(static_cast<std::uint16_t*>(deviceVoxels),
                                                  static_cast<const std::uint32_t*>(values.get()), nullptr, cov, box);
      break;
    case VoxelType::kFloat32:
      compositeKernel<<<grid, block, 0, stream>>>(static_cast<float*>(deviceVoxels), nullptr,
                                                  static_cast<const float*>(values.get()), cov, box);
      break;
  }
  UNVEIL_CUDA_CHECK(cudaGetLastError());
  UNVEIL_CUDA_CHECK(cudaStreamSynchronize(stream));
  if (timing) timing->compositeMs = msSince(start);
}

Volume compositeThreatCuda(const Volume& bag, const Projection& projection, TipCudaTiming* timing) {
  checkProjectionFits(bag, projection);
  TipCudaTiming local;
  const std::size_t bytes = bag.bytes().size();
  DeviceBuffer resident(bytes);
  auto start = std::chrono::steady_clock::now();
  UNVEIL_CUDA_CHECK(cudaMemcpy(resident.get(), bag.bytes().data(), bytes, cudaMemcpyHostToDevice));
  local.uploadMs = msSince(start);
  // The resident bag stays as it is: the threat goes into a device copy of it.
  DeviceBuffer copy(bytes);
  start = std::chrono::steady_clock::now();
  UNVEIL_CUDA_CHECK(cudaMemcpy(copy.get(), resident.get(), bytes, cudaMemcpyDeviceToDevice));
  UNVEIL_CUDA_CHECK(cudaDeviceSynchronize());
  local.copyMs = msSince(start);
  compositeThreatOnDevice(copy.get(), projection, nullptr, &local);
  Volume out(bag.type(), bag.dims(), bag.spacingMm());
  out.name = bag.name;
  out.provenance = bag.provenance;
  out.setValueRange(bag.valueMin(), bag.valueMax());
  start = std::chrono::steady_clock::now();
  UNVEIL_CUDA_CHECK(cudaMemcpy(out.bytes().data(), copy.get(), bytes, cudaMemcpyDeviceToHost));
  local.downloadMs = msSince(start);
  if (timing) *timing = local;
  return out;
}

}  // namespace unveil
