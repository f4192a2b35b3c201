// The CUDA backend: volumes resident as 3-D textures, the per-pixel core run as one kernel per frame.
#include <cuda_runtime.h>

#include <algorithm>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "render/backend.h"
#include "render/core/ray_march.h"
#include "render/cuda/cuda_benchmarks.h"
#include "render/cuda/cuda_check.h"
#include "render/cuda/cuda_launch_shape.h"
#include "render/cuda/cuda_sampler.h"
#include "render/cuda/cuda_tile_order.h"
#include "render/cuda/lens_path_cuda.h"
#include "render/cuda/nvjpeg_api.h"
#include "render/tile_order.h"
#include "render/volume/normal_volume.h"
#include "render/volume/skip_grid.h"
#include "render/work_estimate.h"

namespace unveil {

namespace {

// The default launch shape (CudaLaunchShape{}), also used by the small kernels beside the render.
constexpr int kBlockX = 16;
constexpr int kBlockY = 8;
// Memory kept free on the card when admitting a volume, for frame buffers and other sessions' work.
constexpr std::uint64_t kDeviceReserveBytes = 256ull << 20;
// Slices queued on the stream at once: the next is queued while the host waits for the one before, so that
// checking between launches leaves the card no gap.
constexpr int kSlicesInFlight = 2;

__device__ __forceinline__ unsigned char toByte(float v) {
  return static_cast<unsigned char>(__float2int_rn(fminf(fmaxf(v, 0.f), 1.f) * 255.f));
}

// Blocks resident per SM that the register budget must allow: six blocks of 128 threads hold 80 registers each.
// The texture-fetch latency of the march loop hides behind the other warps, so occupancy is worth more than
// the few registers the compiler would otherwise use.
constexpr int kMinBlocksPerSm = 6;
static_assert(CudaLaunchShape{}.blockX == kBlockX && CudaLaunchShape{}.blockY == kBlockY &&
                  CudaLaunchShape{}.minBlocksPerSm == kMinBlocksPerSm && !CudaLaunchShape{}.warpTile,
              "the default launch shape is the one the kernel is tuned for");

// Renders the rows [rowBegin, rowEnd) of the frame (one slice), each pixel as in a launch over the whole frame.
// Any block of at most MaxThreads threads (a multiple of 32) may launch it. WarpTile maps each warp's 32 threads
// onto an 8x4 pixel tile of the block (the block a multiple of 8x4) instead of a row strip: the same pixels, each
// rendered by the same code, in another order. With `tileOrder` (a one-dimensional grid) block i renders the tile
// tileOrder[i] names (render/tile_order.h: column | row << 16, rows counted from rowBegin) instead of the tile at
// its own grid position. With `blockTimes` each block writes when it started and ended on the card's global timer
// (ns) and its SM, three words at its grid index: for the benchmarks' view of how the blocks were scheduled.
template <class Sampler, int MaxThreads, int MinBlocks, bool WarpTile>
__global__ void __launch_bounds__(MaxThreads, MinBlocks)
    renderKernel(const __grid_constant__ RenderParams params, Sampler sampler, uchar4* out,
                             unsigned long long* counters, int rowBegin, int rowEnd, const std::uint32_t* tileOrder,
                             unsigned long long* blockTimes) {
  const unsigned thread = threadIdx.x + threadIdx.y * blockDim.x;
  // In shared memory, not a register held through the march: the kernel's registers are at their budget.
  __shared__ unsigned long long blockStartNs;
  if (blockTimes != nullptr && thread == 0) {
    unsigned long long now;
    asm volatile("mov.u64 %0, %%globaltimer;" : "=l"(now));
    blockStartNs = now;
  }
  unsigned tileX = blockIdx.x, tileY = blockIdx.y;
  if (tileOrder != nullptr) {
    const std::uint32_t code = tileOrder[blockIdx.x];
    tileX = code & 0xffffu;
    tileY = code >> 16;
  }
  int x, y;
  if constexpr (WarpTile) {
    const unsigned warp = thread / 32, lane = thread % 32;
    const unsigned warpsPerRow = blockDim.x / kCudaWarpTileX;
    x = static_cast<int>(tileX * blockDim.x + (warp % warpsPerRow) * kCudaWarpTileX + lane % kCudaWarpTileX);
    y = static_cast<int>(tileY * blockDim.y + (warp / warpsPerRow) * kCudaWarpTileY + lane / kCudaWarpTileX) +
        rowBegin;
  } else {
    x = static_cast<int>(tileX * blockDim.x + threadIdx.x);
    y = static_cast<int>(tileY * blockDim.y + threadIdx.y) + rowBegin;
  }
  std::uint32_t samples = 0, gradients = 0;
  if (x < params.camera.width && y < rowEnd) {
    const Vec4f c = renderPixel(params, sampler, x, y, &samples, &gradients);
    out[static_cast<std::size_t>(y) * params.camera.width + x] = make_uchar4(toByte(c.x), toByte(c.y), toByte(c.z), toByte(c.w));
  }
  // One atomic per warp and counter keeps the bookkeeping off the critical path.
  const unsigned warpSamples = __reduce_add_sync(0xffffffffu, samples);
  const unsigned warpGradients = __reduce_add_sync(0xffffffffu, gradients);
  if (thread % 32 == 0) {
    if (warpSamples) atomicAdd(&counters[0], warpSamples);
    if (warpGradients) atomicAdd(&counters[1], warpGradients);
  }
  if (blockTimes != nullptr) {  // the same for every thread of the block, so all of them reach the barrier
    __syncthreads();
    if (thread == 0) {
      unsigned long long endNs = 0;
      unsigned sm = 0;
      asm volatile("mov.u64 %0, %%globaltimer;" : "=l"(endNs));
      asm volatile("mov.u32 %0, %%smid;" : "=r"(sm));
      const std::size_t i = 3 * (static_cast<std::size_t>(blockIdx.y) * gridDim.x + blockIdx.x);
      blockTimes[i] = blockStartNs;
      blockTimes[i + 1] = endNs;
      blockTimes[i + 2] = sm;
    }
  }
}

template <class Sampler>
using RenderKernelFn = void (*)(const RenderParams, Sampler, uchar4*, unsigned long long*, int, int,
                                const std::uint32_t*, unsigned long long*);

// The kernel of the default shape: the one the server uses, for both gradient modes.
template <class Sampler>
RenderKernelFn<Sampler> defaultRenderKernel() {
  return renderKernel<Sampler, kBlockX * kBlockY, kMinBlocksPerSm, false>;
}

// The kernel a shape launches (central differences). Other shapes than the default are built only with their
// register budget (resident threads per SM, MaxThreads x 1): __launch_bounds__(T, B) and (T x B, 1) give ptxas
// the same register limit, and one instantiation per budget keeps the build time.
template <int Resident>
RenderKernelFn<CudaTextureSampler> residentKernel(bool warpTile) {
  return warpTile ? renderKernel<CudaTextureSampler, Resident, 1, true> : renderKernel<CudaTextureSampler, Resident, 1, false>;
}
// The cell distances' kernel (CudaLaunchShape::cellDistances): one register budget, the default's, without warpTile.
RenderKernelFn<CudaCellDistanceSampler> cellDistanceKernelFor(const CudaLaunchShape& shape) {
  if (!shape.cellDistances || shape.warpTile || shape.residentThreads() != kCudaCellDistanceResidentThreads) {
    throw BackendError("launch shape " + cudaLaunchShapeName(shape) + ": no cell-distance kernel is built for it");
  }
  static_assert(kCudaCellDistanceResidentThreads == kBlockX * kBlockY * kMinBlocksPerSm, "the default's budget");
  return shape.blockX == kBlockX && shape.blockY == kBlockY
             ? defaultRenderKernel<CudaCellDistanceSampler>()
             : renderKernel<CudaCellDistanceSampler, kCudaCellDistanceResidentThreads, 1, false>;
}

RenderKernelFn<CudaTextureSampler> centralKernelFor(const CudaLaunchShape& shape) {
  if (cudaKernelShape(shape) == CudaLaunchShape{}) return defaultRenderKernel<CudaTextureSampler>();
  static_assert(sizeof(kCudaResidentThreadChoices) / sizeof(int) == 3, "one case below per register budget");
  switch (shape.residentThreads()) {
    case 512: return residentKernel<512>(shape.warpTile);
    case 768: return residentKernel<768>(shape.warpTile);
    case 1024: return residentKernel<1024>(shape.warpTile);
    default: break;
  }
  throw BackendError(cudaLaunchShapeProblem(shape));
}

// nvJPEG takes interleaved RGB: drop the alpha byte on the device.
__global__ void packRgbKernel(const uchar4* rgba, unsigned char* rgb, int width, int height) {
  const int x = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
  const int y = static_cast<int>(blockIdx.y * blockDim.y + threadIdx.y);
  if (x >= width || y >= height) return;
  const std::size_t i = static_cast<std::size_t>(y) * width + x;
  const uchar4 p = rgba[i];
  rgb[3 * i] = p.x;
  rgb[3 * i + 1] = p.y;
  rgb[3 * i + 2] = p.z;
}

__global__ void fetchKernel(cudaTextureObject_t texture, Vec3f dims, int width, int height, int steps, float* sink) {
  const int x = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
  const int y = static_cast<int>(blockIdx.y * blockDim.y + threadIdx.y);
  if (x >= width || y >= height) return;
  // Rays along z through a grid spanning the volume, as coherent as primary rays.
  const float px = (static_cast<float>(x) + 0.5f) / static_cast<float>(width) * dims.x;
  const float py = (static_cast<float>(y) + 0.5f) / static_cast<float>(height) * dims.y;
  const float dz = dims.z / static_cast<float>(steps);
  float acc = 0.f;
  for (int i = 0; i < steps; ++i) acc += tex3D<float>(texture, px + 0.37f * i * 0.01f, py, (static_cast<float>(i) + 0.5f) * dz);
  if (acc == -1.f) sink[0] = acc;  // keeps the loads alive without writing
}

struct DeviceVolume {
  cudaArray_t array = nullptr;
  cudaTextureObject_t texture = 0;
  cudaTextureObject_t pointTexture = 0;  // the raw voxels, unfiltered: what the lens path search classifies
  cudaArray_t gradientArray = nullptr;  // only with GradientMode::kPrecomputed
  cudaTextureObject_t gradientTexture = 0;
  std::uint64_t bytes = 0;
  float fetchScale = 1.f;  // integer textures read as raw / typeMax
};

cudaChannelFormatDesc channelFor(VoxelType type) {
  switch (type) {
    case VoxelType::kUint8: return cudaCreateChannelDesc<unsigned char>();
    case VoxelType::kUint16: return cudaCreateChannelDesc<unsigned short>();
    case VoxelType::kFloat32: break;
  }
  return cudaCreateChannelDesc<float>();
}

DeviceVolume uploadVolume(const Volume& volume, std::uint64_t budgetLeft) {
  const Vec3i d = volume.dims();
  const std::uint64_t bytes = volume.memoryBytes();
  std::size_t freeBytes = 0, totalBytes = 0;
  UNVEIL_CUDA_CHECK(cudaMemGetInfo(&freeBytes, &totalBytes));
  if (bytes > budgetLeft) {
    throw BackendError("volume '" + volume.name + "' needs " + std::to_string((bytes + (1 << 20) - 1) >> 20) +
                       " MiB on the GPU, the volume budget has " + std::to_string(budgetLeft >> 20) +
                       " MiB left; unload a volume first");
  }
  if (bytes + kDeviceReserveBytes > freeBytes) {
    throw BackendError("volume '" + volume.name + "' needs " + std::to_string(bytes >> 20) + " MiB on the GPU, " +
                       std::to_string(freeBytes >> 20) + " MiB are free (keeping " +
                       std::to_string(kDeviceReserveBytes >> 20) + " MiB in reserve); unload a volume first");
  }
  DeviceVolume dv;
  dv.bytes = bytes;
  const cudaChannelFormatDesc channel = channelFor(volume.type());
  const cudaExtent extent = make_cudaExtent(static_cast<std::size_t>(d.x), static_cast<std::size_t>(d.y),
                                            static_cast<std::size_t>(d.z));
  UNVEIL_CUDA_CHECK(cudaMalloc3DArray(&dv.array, &channel, extent));
  try {
    cudaMemcpy3DParms copy{};
    copy.srcPtr = make_cudaPitchedPtr(const_cast<std::byte*>(volume.bytes().data()),
                                      static_cast<std::size_t>(d.x) * voxelTypeBytes(volume.type()),
                                      static_cast<std::size_t>(d.x), static_cast<std::size_t>(d.y));
    copy.dstArray = dv.array;
    copy.extent = extent;
    copy.kind = cudaMemcpyHostToDevice;
    UNVEIL_CUDA_CHECK(cudaMemcpy3D(&copy));
    cudaResourceDesc resource{};
    resource.resType = cudaResourceTypeArray;
    resource.res.array.array = dv.array;
    cudaTextureDesc tex{};
    tex.addressMode[0] = tex.addressMode[1] = tex.addressMode[2] = cudaAddressModeClamp;
    tex.filterMode = cudaFilterModeLinear;
    tex.normalizedCoords = 0;
    tex.readMode = volume.type() == VoxelType::kFloat32 ? cudaReadModeElementType : cudaReadModeNormalizedFloat;
    UNVEIL_CUDA_CHECK(cudaCreateTextureObject(&dv.texture, &resource, &tex, nullptr));
    cudaTextureDesc point = tex;
    point.filterMode = cudaFilterModePoint;
    point.readMode = cudaReadModeElementType;
    UNVEIL_CUDA_CHECK(cudaCreateTextureObject(&dv.pointTexture, &resource, &point, nullptr));
  } catch (...) {
    if (dv.texture) cudaDestroyTextureObject(dv.texture);
    cudaFreeArray(dv.array);
    throw;
  }
  dv.fetchScale = volume.type() == VoxelType::kUint8 ? 255.f : volume.type() == VoxelType::kUint16 ? 65535.f : 1.f;
  return dv;
}

// Unit normals from central differences of the normalised values, as signed 8-bit per component.
void uploadGradients(const Volume& volume, DeviceVolume& dv) {
  static_assert(sizeof(PackedNormal) == sizeof(char4), "a packed normal is uploaded as one char4");
  const Vec3i d = volume.dims();
  const std::vector<PackedNormal> normals = computeUnitNormals(volume);
  const cudaChannelFormatDesc channel = cudaCreateChannelDesc<char4>();
  const cudaExtent extent = make_cudaExtent(static_cast<std::size_t>(d.x), static_cast<std::size_t>(d.y),
                                            static_cast<std::size_t>(d.z));
  UNVEIL_CUDA_CHECK(cudaMalloc3DArray(&dv.gradientArray, &channel, extent));
  cudaMemcpy3DParms copy{};
  copy.srcPtr = make_cudaPitchedPtr(const_cast<PackedNormal*>(normals.data()), static_cast<std::size_t>(d.x) * sizeof(char4),
                                    static_cast<std::size_t>(d.x), static_cast<std::size_t>(d.y));
  copy.dstArray = dv.gradientArray;
  copy.extent = extent;
  copy.kind = cudaMemcpyHostToDevice;
  UNVEIL_CUDA_CHECK(cudaMemcpy3D(&copy));
  cudaResourceDesc resource{};
  resource.resType = cudaResourceTypeArray;
  resource.res.array.array = dv.gradientArray;
  cudaTextureDesc tex{};
  tex.addressMode[0] = tex.addressMode[1] = tex.addressMode[2] = cudaAddressModeClamp;
  tex.filterMode = cudaFilterModeLinear;
  tex.normalizedCoords = 0;
  tex.readMode = cudaReadModeNormalizedFloat;
  UNVEIL_CUDA_CHECK(cudaCreateTextureObject(&dv.gradientTexture, &resource, &tex, nullptr));
  dv.bytes += volume.voxelCount() * sizeof(char4);
}

void releaseVolume(DeviceVolume& dv) {
  if (dv.gradientTexture) cudaDestroyTextureObject(dv.gradientTexture);
  if (dv.gradientArray) cudaFreeArray(dv.gradientArray);
  if (dv.pointTexture) cudaDestroyTextureObject(dv.pointTexture);
  if (dv.texture) cudaDestroyTextureObject(dv.texture);
  if (dv.array) cudaFreeArray(dv.array);
  dv = DeviceVolume{};
}

// Device or page-locked host memory that grows on demand and is reused across frames.
struct DeviceMemory {
  static cudaError_t allocate(void** p, std::size_t bytes) { return cudaMalloc(p, bytes); }
  static void release(void* p) { cudaFree(p); }
};
struct PinnedHostMemory {
  static cudaError_t allocate(void** p, std::size_t bytes) { return cudaMallocHost(p, bytes); }
  static void release(void* p) { cudaFreeHost(p); }
};

template <typename T, typename Memory>
class GrowingBuffer {
 public:
  GrowingBuffer() = default;
  GrowingBuffer(const GrowingBuffer&) = delete;
  GrowingBuffer& operator=(const GrowingBuffer&) = delete;
  ~GrowingBuffer() { Memory::release(ptr_); }
  T* ensure(std::size_t count) {
    if (count > capacity_) {
      Memory::release(ptr_);
      ptr_ = nullptr;
      capacity_ = 0;
      void* p = nullptr;
      UNVEIL_CUDA_CHECK(Memory::allocate(&p, count * sizeof(T)));
      ptr_ = static_cast<T*>(p);
      capacity_ = count;
    }
    return ptr_;
  }
  T* get() const { return ptr_; }

 private:
  T* ptr_ = nullptr;
  std::size_t capacity_ = 0;
};

template <typename T>
using DeviceBuffer = GrowingBuffer<T, DeviceMemory>;
template <typename T>
using PinnedBuffer = GrowingBuffer<T, PinnedHostMemory>;

// A host table of clear-cell distances (LoadedVolume::clearDistances) on the device, uploaded when the frame's table
// is another one; the host table is held while its copy is in use, so that it is never another table at the same
// address.
class DeviceCellDistances {
 public:
  const std::uint8_t* sync(std::shared_ptr<const std::vector<std::uint8_t>> host, cudaStream_t stream) {
    if (host != held_) {
      std::uint8_t* d = device_.ensure(host->size());
      UNVEIL_CUDA_CHECK(cudaMemcpyAsync(d, host->data(), host->size(), cudaMemcpyHostToDevice, stream));
      UNVEIL_CUDA_CHECK(cudaStreamSynchronize(stream));
      held_ = std::move(host);
    }
    return device_.get();
  }

 private:
  std::shared_ptr<const std::vector<std::uint8_t>> held_;
  DeviceBuffer<std::uint8_t> device_;
};

// A host vector mirrored on the device, re-uploaded only when its content changes.
template <typename T>
class MirroredTable {
 public:
  const T* sync(const std::vector<T>& host, cudaStream_t stream) {
    if (host.empty()) return nullptr;
    if (host.size() != last_.size() || std::memcmp(host.data(), last_.data(), host.size() * sizeof(T)) != 0) {
      T* d = device_.ensure(host.size());
      UNVEIL_CUDA_CHECK(cudaMemcpyAsync(d, host.data(), host.size() * sizeof(T), cudaMemcpyHostToDevice, stream));
      // The copy reads host memory asynchronously: keep it stable until the stream has consumed it.
      UNVEIL_CUDA_CHECK(cudaStreamSynchronize(stream));
      last_ = host;
    }
    return device_.get();
  }

 private:
  DeviceBuffer<T> device_;
  std::vector<T> last_;
};

// The volumes resident on one device, shared by its render contexts. A frame holds its volume's entry until the
// frame is done, so a volume removed meanwhile is freed only after the frames that read it.
class DeviceVolumeStore {
 public:
  DeviceVolumeStore(int device, std::uint64_t budgetBytes, GradientMode gradients)
      : device_(device), budgetBytes_(budgetBytes), gradientMode_(gradients) {}
  DeviceVolumeStore(const DeviceVolumeStore&) = delete;
  DeviceVolumeStore& operator=(const DeviceVolumeStore&) = delete;

  // The volume's textures, uploaded first when it is not resident yet.
  std::shared_ptr<const DeviceVolume> acquire(const LoadedVolume& volume) {
    std::lock_guard lock(mutex_);
    const auto it = volumes_.find(volume.serial);
    if (it != volumes_.end()) return it->second;
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    const int device = device_;
    std::shared_ptr<DeviceVolume> entry(new DeviceVolume(upload(volume.volume)), [device](DeviceVolume* dv) {
      cudaSetDevice(device);
      releaseVolume(*dv);
      delete dv;
    });
    volumes_.emplace(volume.serial, entry);
    return entry;
  }

  // The volume's textures when it is resident, else null (nothing is uploaded).
  std::shared_ptr<const DeviceVolume> findResident(const LoadedVolume& volume) const {
    std::lock_guard lock(mutex_);
    const auto it = volumes_.find(volume.serial);
    return it == volumes_.end() ? nullptr : it->second;
  }

  void remove(const LoadedVolume& volume) {
    std::shared_ptr<DeviceVolume> entry;
    {
      std::lock_guard lock(mutex_);
      const auto it = volumes_.find(volume.serial);
      if (it == volumes_.end()) return;
      entry = std::move(it->second);
      volumes_.erase(it);
    }
    // Freed here, outside the lock, unless a frame in flight still holds it: then when that frame ends.
  }

  std::uint64_t residentBytes(const LoadedVolume& volume) const {
    std::lock_guard lock(mutex_);
    const auto it = volumes_.find(volume.serial);
    return it == volumes_.end() ? 0 : it->second->bytes;
  }

  int device() const { return device_; }
  GradientMode gradientMode() const { return gradientMode_; }

 private:
  // Call with mutex_ held.
  DeviceVolume upload(const Volume& volume) {
    const std::uint64_t gradientBytes =
        gradientMode_ == GradientMode::kPrecomputed ? volume.voxelCount() * sizeof(char4) : 0;
    const std::uint64_t left = budgetLeft();
    DeviceVolume dv = uploadVolume(volume, left > gradientBytes ? left - gradientBytes : 0);
    if (gradientMode_ == GradientMode::kPrecomputed) {
      try {
        uploadGradients(volume, dv);
      } catch (...) {
        releaseVolume(dv);
        throw;
      }
    }
    return dv;
  }

  // Call with mutex_ held.
  std::uint64_t budgetLeft() const {
    if (budgetBytes_ == 0) return ~0ull;
    std::uint64_t used = 0;
    for (const auto& [key, dv] : volumes_) used += dv->bytes;
    return used >= budgetBytes_ ? 0 : budgetBytes_ - used;
  }

  int device_;
  std::uint64_t budgetBytes_;
  GradientMode gradientMode_;
  mutable std::mutex mutex_;
  // By LoadedVolume::serial, not by address: a volume built where a freed one was must not find its textures.
  std::map<std::uint64_t, std::shared_ptr<DeviceVolume>> volumes_;
};

// Lens path grids solved on the card beside the render contexts: a stream and solver buffers of its own, the
// volumes of the device's store. A volume that is not resident (removed meanwhile) is refused, never uploaded.
class CudaLensPathContext final : public LensPathContext {
 public:
  explicit CudaLensPathContext(std::shared_ptr<DeviceVolumeStore> store)
      : store_(std::move(store)), device_(store_->device()) {
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    UNVEIL_CUDA_CHECK(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking));
    solver_ = std::make_unique<CudaLensPathSolver>(device_, stream_);
  }
  ~CudaLensPathContext() override {
    solver_.reset();
    cudaSetDevice(device_);
    cudaStreamDestroy(stream_);
  }
  CudaLensPathContext(const CudaLensPathContext&) = delete;
  CudaLensPathContext& operator=(const CudaLensPathContext&) = delete;

  LensPathGridField solve(const LoadedVolume& volume, const LensPathGridProblem& problem) override {
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    const std::shared_ptr<const DeviceVolume> dv = store_->findResident(volume);  // held until the solve is done
    if (!dv) throw BackendError("volume '" + volume.id + "' is not resident on cuda:" + std::to_string(device_));
    const CudaPathVolume v{static_cast<std::uint64_t>(dv->pointTexture), volume.volume.type(), volume.volume.dims()};
    return solver_->solve(v, problem);
  }

 private:
  std::shared_ptr<DeviceVolumeStore> store_;
  int device_;
  cudaStream_t stream_ = nullptr;
  std::unique_ptr<CudaLensPathSolver> solver_;
};

class CudaBackend final : public RenderBackend {
 public:
  explicit CudaBackend(std::shared_ptr<DeviceVolumeStore> store) : store_(std::move(store)), device_(store_->device()) {
    int count = 0;
    UNVEIL_CUDA_CHECK(cudaGetDeviceCount(&count));
    if (device_ < 0 || device_ >= count) {
      throw BackendError("GPU " + std::to_string(device_) + " does not exist (" + std::to_string(count) + " found)");
    }
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    UNVEIL_CUDA_CHECK(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking));
    UNVEIL_CUDA_CHECK(cudaEventCreate(&start_));
    UNVEIL_CUDA_CHECK(cudaEventCreate(&stop_));
    UNVEIL_CUDA_CHECK(cudaEventCreate(&encoded_));
    for (cudaEvent_t& e : sliceDone_) UNVEIL_CUDA_CHECK(cudaEventCreateWithFlags(&e, cudaEventDisableTiming));
    UNVEIL_CUDA_CHECK(cudaMalloc(&sampleCount_, 2 * sizeof(unsigned long long)));
    // nvJPEG's set-up takes tens of milliseconds per context: pay it here, not in the first frame of a session
    // (on the GPU machine, lazy set-up on each of four workers put 285 ms into a fresh server's p99 latency).
    gpuJpegReady();
  }

  ~CudaBackend() override {
    cudaSetDevice(device_);
    cudaFree(sampleCount_);
    if (jpegApi_) {
      jpegApi_->encoderParamsDestroy(jpegParams_);
      jpegApi_->encoderStateDestroy(jpegState_);
      jpegApi_->destroy(jpegHandle_);
    }
    for (cudaEvent_t e : sliceDone_) cudaEventDestroy(e);
    cudaEventDestroy(encoded_);
    cudaEventDestroy(start_);
    cudaEventDestroy(stop_);
    cudaStreamDestroy(stream_);
  }

  std::string name() const override { return "cuda:" + std::to_string(device_); }

  std::uint64_t freeDeviceBytes() const override {
    std::size_t freeBytes = 0, totalBytes = 0;
    if (cudaSetDevice(device_) != cudaSuccess || cudaMemGetInfo(&freeBytes, &totalBytes) != cudaSuccess) return 0;
    return freeBytes;
  }

  void addVolume(const LoadedVolume& volume) override { store_->acquire(volume); }
  void removeVolume(const LoadedVolume& volume) override { store_->remove(volume); }
  std::uint64_t residentBytes(const LoadedVolume& volume) const override { return store_->residentBytes(volume); }

  RenderStats renderRows(const LoadedVolume& volume, const PreparedFrame& frame, RowBand rows, ImageRgba8& out,
                         const RenderControl& control) override {
    const int w = frame.params.camera.width, h = frame.params.camera.height;
    const RowBand band = rows.within(h);
    const std::size_t pixels = static_cast<std::size_t>(w) * band.rows();
    uchar4* dOut = launchFrame(volume, frame, band, control);
    uchar4* host = pinned_.ensure(std::max<std::size_t>(pixels, 1));
    const std::size_t first = static_cast<std::size_t>(w) * band.y0;
    UNVEIL_CUDA_CHECK(
        cudaMemcpyAsync(host, dOut + first, pixels * sizeof(uchar4), cudaMemcpyDeviceToHost, stream_));
    const RenderStats stats = finishFrame();
    if (out.width != w || out.height != h) out = ImageRgba8(w, h);
    std::memcpy(out.pixels.data() + first * sizeof(uchar4), host, pixels * sizeof(uchar4));
    return stats;
  }

  std::string jpegEncoderName() const override {
    return const_cast<CudaBackend*>(this)->gpuJpegReady() ? "nvjpeg" : "turbojpeg";
  }
  std::string jpegFallbackReason() const override { return jpegWhy_; }

  // Valid while the volume stays resident.
  cudaTextureObject_t textureOf(const LoadedVolume& volume) { return store_->acquire(volume)->texture; }

 protected:
  EncodedImage renderJpegFrame(const LoadedVolume& volume, const PreparedFrame& frame, const JpegSettings& settings,
                               JpegEncoder& fallback, ImageRgba8& scratch, const RenderControl& control) override {
    if (!gpuJpegReady()) return RenderBackend::renderJpegFrame(volume, frame, settings, fallback, scratch, control);
    const int w = frame.params.camera.width, h = frame.params.camera.height;
    const std::size_t pixels = static_cast<std::size_t>(w) * h;
    uchar4* dOut = launchFrame(volume, frame, RowBand{0, h}, control);
    unsigned char* dRgb = rgb_.ensure(pixels * 3);
    const dim3 block(kBlockX, kBlockY);
    const dim3 grid(static_cast<unsigned>((w + kBlockX - 1) / kBlockX), static_cast<unsigned>((h + kBlockY - 1) / kBlockY));
    packRgbKernel<<<grid, block, 0, stream_>>>(dOut, dRgb, w, h);
    UNVEIL_CUDA_CHECK(cudaGetLastError());
    const nvjpeg::Stream stream = reinterpret_cast<nvjpeg::Stream>(stream_);
    const nvjpeg::Api& api = *jpegApi_;
    checkJpeg(api.encoderParamsSetQuality(jpegParams_, std::clamp(settings.quality, 1, 100), stream), "SetQuality");
    const nvjpeg::ChromaSubsampling css = settings.subsampling == ChromaSubsampling::k444   ? nvjpeg::kCss444
                                          : settings.subsampling == ChromaSubsampling::k422 ? nvjpeg::kCss422
                                                                                            : nvjpeg::kCss420;
    checkJpeg(api.encoderParamsSetSamplingFactors(jpegParams_, css, stream), "SetSamplingFactors");
    nvjpeg::Image image{};
    image.channel[0] = dRgb;
    image.pitch[0] = static_cast<std::size_t>(w) * 3;
    checkJpeg(api.encodeImage(jpegHandle_, jpegState_, jpegParams_, &image, nvjpeg::kInputRgbi, w, h, stream),
              "EncodeImage");
    UNVEIL_CUDA_CHECK(cudaEventRecord(encoded_, stream_));
    std::size_t length = 0;
    checkJpeg(api.encodeRetrieveBitstream(jpegHandle_, jpegState_, nullptr, &length, stream), "RetrieveBitstream");
    unsigned char* host = jpegHost_.ensure(length);
    checkJpeg(api.encodeRetrieveBitstream(jpegHandle_, jpegState_, host, &length, stream), "RetrieveBitstream");
    EncodedImage out;
    out.stats = finishFrame();
    float encodeMs = 0.f;
    UNVEIL_CUDA_CHECK(cudaEventElapsedTime(&encodeMs, stop_, encoded_));
    out.encodeMs = encodeMs;
    out.width = w;
    out.height = h;
    out.bytes.assign(host, host + length);
    out.encoder = "nvjpeg";
    return out;
  }

 public:
  LensPathGridField solveLensPathGrid(const LoadedVolume& volume, const LensPathGridProblem& problem) override {
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    const std::shared_ptr<const DeviceVolume> dv = store_->acquire(volume);  // held until the solve is done
    if (!lensPath_) lensPath_ = std::make_unique<CudaLensPathSolver>(device_, stream_);
    const CudaPathVolume v{static_cast<std::uint64_t>(dv->pointTexture), volume.volume.type(), volume.volume.dims()};
    return lensPath_->solve(v, problem);
  }
  std::unique_ptr<LensPathContext> makeLensPathContext() const override {
    return std::make_unique<CudaLensPathContext>(store_);
  }
  CudaPathTiming lastLensPathTiming() const { return lensPath_ ? lensPath_->lastTiming() : CudaPathTiming{}; }

  CudaKernelInfo setLaunchShape(const CudaLaunchShape& shape) {
    if (const std::string problem = cudaLaunchShapeProblem(shape); !problem.empty()) throw BackendError(problem);
    if (store_->gradientMode() == GradientMode::kPrecomputed && !(cudaKernelShape(shape) == CudaLaunchShape{})) {
      throw BackendError("launch shape " + cudaLaunchShapeName(shape) + ": with precomputed gradients only the default " +
                         cudaLaunchShapeName(CudaLaunchShape{}) + " is built");
    }
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    const void* kernel = store_->gradientMode() == GradientMode::kPrecomputed
                             ? reinterpret_cast<const void*>(defaultRenderKernel<CudaPrecomputedGradientSampler>())
                         : shape.cellDistances ? reinterpret_cast<const void*>(cellDistanceKernelFor(shape))
                                               : reinterpret_cast<const void*>(centralKernelFor(shape));
    cudaFuncAttributes attributes{};
    UNVEIL_CUDA_CHECK(cudaFuncGetAttributes(&attributes, kernel));
    CudaKernelInfo info;
    info.registers = attributes.numRegs;
    info.localBytes = static_cast<int>(attributes.localSizeBytes);
    UNVEIL_CUDA_CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&info.activeBlocksPerSm, kernel, shape.threads(), 0));
    chosenShape_ = shape;
    return info;
  }

  void clearLaunchShape() { chosenShape_.reset(); }
  void recordBlockTimes(bool on) { recordBlockTimes_ = on; }
  std::vector<CudaBlockTime> lastBlockTimes() const { return blockTimes_; }

 private:
  // Launches the rows `band` of the frame in slices, looking at `control` before each launch; the RGBA result
  // lands in the returned device buffer (the frame's size, the band's rows written). The last slices may still be
  // running on the stream at return. When the control stops the render, waits for the slices launched and throws
  // RenderCancelled with their work.
  uchar4* launchFrame(const LoadedVolume& volume, const PreparedFrame& frame, RowBand band,
                      const RenderControl& control) {
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    inFlight_ = store_->acquire(volume);
    const DeviceVolume& dv = *inFlight_;
    RenderParams params = frame.params;
    params.transferFunction.entries = lut_.sync(frame.lut, stream_);
    params.focusTransferFunction.entries =
        frame.focusLut.empty() ? params.transferFunction.entries : focusLut_.sync(frame.focusLut, stream_);
    if (params.skip.enabled) params.skip.occupied = occupied_.sync(*frame.occupied, stream_);
    if (params.focusSkip.enabled) {
      params.focusSkip.occupied =
          frame.focusOccupied == nullptr ? params.skip.occupied : focusOccupied_.sync(*frame.focusOccupied, stream_);
    }
    const Volume& v = volume.volume;
    CudaTextureSampler sampler;
    sampler.texture = dv.texture;
    const float range = v.valueMax() - v.valueMin();
    sampler.scale = dv.fetchScale / range;
    sampler.offset = -v.valueMin() / range;

    const int w = params.camera.width, h = params.camera.height;
    uchar4* dOut = output_.ensure(static_cast<std::size_t>(w) * h);
    UNVEIL_CUDA_CHECK(cudaMemsetAsync(sampleCount_, 0, 2 * sizeof(unsigned long long), stream_));
    // A benchmark's shape, else the one for the frame's size (the precomputed gradients' kernel is built for the
    // default only).
    const CudaLaunchShape shape = chosenShape_   ? *chosenShape_
                                  : dv.gradientTexture ? CudaLaunchShape{}
                                                       : cudaShapeForFrame(static_cast<long long>(params.camera.width) *
                                                                           params.camera.height);
    const dim3 block(static_cast<unsigned>(shape.blockX), static_cast<unsigned>(shape.blockY));
    // setLaunchShape admits only the default shape with precomputed gradients.
    const RenderKernelFn<CudaTextureSampler> central =
        dv.gradientTexture || shape.cellDistances ? nullptr : centralKernelFor(shape);
    const RenderKernelFn<CudaCellDistanceSampler> cells =
        !dv.gradientTexture && shape.cellDistances ? cellDistanceKernelFor(shape) : nullptr;
    CudaCellDistanceSampler cellSampler;
    if (cells != nullptr) {
      static_cast<CudaTextureSampler&>(cellSampler) = sampler;
      cellSampler.nx = v.dims().x;
      cellSampler.ny = v.dims().y;
      cellSampler.nz = v.dims().z;
      // The CPU's tables for the frame's transfer functions, built on the host on first use and kept on the card
      // while frames use them; only this kernel reads them.
      if (params.skip.enabled) {
        params.skip.cellDistance =
            cellDistances_.sync(volume.clearDistances(clearCellLevel(params.transferFunction.visibleFrom)), stream_);
      }
      if (params.focusSkip.enabled) {
        params.focusSkip.cellDistance = focusCellDistances_.sync(
            volume.clearDistances(clearCellLevel(params.focusTransferFunction.visibleFrom)), stream_);
      }
    }
    // Most frames fit one slice, which the quick bound tells without a pass over the rows.
    std::vector<RowBand> slices;
    if (band.rows() > 0) {
      slices = quickSampleBound(frame, v) <= kCudaSliceSampleBound
                   ? std::vector<RowBand>{band}
                   : splitRowsByWork(frame, v, band, kCudaSliceSampleBound, shape.blockY);
    }
    // Each slice's blocks, as the grid holds them: with longestFirst, its tiles in order and one copy for the frame.
    const auto tilesOf = [&](RowBand slice) {
      return static_cast<std::size_t>((w + shape.blockX - 1) / shape.blockX) *
             static_cast<std::size_t>((slice.rows() + shape.blockY - 1) / shape.blockY);
    };
    std::vector<std::size_t> firstTile(slices.size() + 1, 0);
    for (std::size_t i = 0; i < slices.size(); ++i) firstTile[i + 1] = firstTile[i] + tilesOf(slices[i]);
    // The frame's time on the card starts before its tiles are ordered: the order is part of the frame's cost.
    UNVEIL_CUDA_CHECK(cudaEventRecord(start_, stream_));
    const std::uint32_t* dOrder = nullptr;
    if (shape.longestFirst && firstTile.back() > 0) {
      // Ordered on the card, ahead of the slices on the same stream: no host work and no copy.
      std::uint32_t* d = tileOrder_.ensure(firstTile.back());
      for (std::size_t i = 0; i < slices.size(); ++i) {
        tileOrderer_.orderTiles(params, slices[i], shape.blockX, shape.blockY, d + firstTile[i], stream_);
      }
      dOrder = d;
    }
    unsigned long long* dTimes = recordBlockTimes_ ? blockTimesDevice_.ensure(3 * std::max<std::size_t>(firstTile.back(), 1))
                                                   : nullptr;
    blockTimes_.clear();
    blockRecord_ = BlockRecord{};
    if (dTimes != nullptr) blockRecord_ = BlockRecord{firstTile, dOrder != nullptr, (w + shape.blockX - 1) / shape.blockX, 0};
    auto launch = [&](std::size_t i) {
      const RowBand slice = slices[i];
      const dim3 grid = dOrder != nullptr ? dim3(static_cast<unsigned>(tilesOf(slice)))
                                          : dim3(static_cast<unsigned>((w + shape.blockX - 1) / shape.blockX),
                                                 static_cast<unsigned>((slice.rows() + shape.blockY - 1) / shape.blockY));
      const std::uint32_t* order = dOrder != nullptr ? dOrder + firstTile[i] : nullptr;
      unsigned long long* times = dTimes != nullptr ? dTimes + 3 * firstTile[i] : nullptr;
      if (dv.gradientTexture) {
        defaultRenderKernel<CudaPrecomputedGradientSampler>()<<<grid, block, 0, stream_>>>(
            params, CudaPrecomputedGradientSampler{sampler, dv.gradientTexture}, dOut, sampleCount_, slice.y0, slice.y1,
            order, times);
      } else if (cells != nullptr) {
        cells<<<grid, block, 0, stream_>>>(params, cellSampler, dOut, sampleCount_, slice.y0, slice.y1, order, times);
      } else {
        central<<<grid, block, 0, stream_>>>(params, sampler, dOut, sampleCount_, slice.y0, slice.y1, order, times);
      }
      UNVEIL_CUDA_CHECK(cudaGetLastError());
    };
    framePixels_ = 0;
    for (std::size_t i = 0; i < slices.size(); ++i) {
      if (i >= kSlicesInFlight) UNVEIL_CUDA_CHECK(cudaEventSynchronize(sliceDone_[i % kSlicesInFlight]));
      if (const RenderStop reason = control.stopReason(); reason != RenderStop::kNone) {
        UNVEIL_CUDA_CHECK(cudaEventRecord(stop_, stream_));
        throw RenderCancelled(reason, finishFrame());
      }
      launch(i);
      ++blockRecord_.slicesLaunched;
      UNVEIL_CUDA_CHECK(cudaEventRecord(sliceDone_[i % kSlicesInFlight], stream_));
      framePixels_ += static_cast<std::uint64_t>(w) * slices[i].rows();
    }
    UNVEIL_CUDA_CHECK(cudaEventRecord(stop_, stream_));
    return dOut;
  }

  // Waits for the stream and reports the kernel's time and work.
  RenderStats finishFrame() {
    unsigned long long* counts = counts_.ensure(2);
    UNVEIL_CUDA_CHECK(cudaMemcpyAsync(counts, sampleCount_, 2 * sizeof(unsigned long long), cudaMemcpyDeviceToHost, stream_));
    UNVEIL_CUDA_CHECK(cudaStreamSynchronize(stream_));
    inFlight_.reset();
    readBlockTimes();
    float kernelMs = 0.f;
    UNVEIL_CUDA_CHECK(cudaEventElapsedTime(&kernelMs, start_, stop_));
    RenderStats stats;
    stats.renderMs = kernelMs;
    stats.samples = counts[0];
    stats.gradients = counts[1];
    stats.pixels = framePixels_;
    return stats;
  }

  // The block times of the slices launched (recordBlockTimes), once the stream is done with them.
  void readBlockTimes() {
    const BlockRecord& r = blockRecord_;
    if (r.firstTile.empty() || r.slicesLaunched == 0) return;
    const std::size_t blocks = r.firstTile[r.slicesLaunched];
    std::vector<unsigned long long> raw(3 * blocks);
    UNVEIL_CUDA_CHECK(cudaMemcpy(raw.data(), blockTimesDevice_.get(), raw.size() * sizeof(unsigned long long),
                                 cudaMemcpyDeviceToHost));
    std::vector<std::uint32_t> order(r.ordered ? blocks : 0);
    if (r.ordered) {
      UNVEIL_CUDA_CHECK(cudaMemcpy(order.data(), tileOrder_.get(), blocks * sizeof(std::uint32_t), cudaMemcpyDeviceToHost));
    }
    blockTimes_.reserve(blocks);
    for (std::size_t slice = 0; slice < r.slicesLaunched; ++slice) {
      for (std::size_t b = r.firstTile[slice]; b < r.firstTile[slice + 1]; ++b) {
        const std::size_t local = b - r.firstTile[slice];
        const std::uint32_t tile =
            r.ordered ? order[b]
                      : tileCode(static_cast<std::uint32_t>(local % static_cast<std::size_t>(r.tilesX)),
                                 static_cast<std::uint32_t>(local / static_cast<std::size_t>(r.tilesX)));
        blockTimes_.push_back(CudaBlockTime{raw[3 * b], raw[3 * b + 1], static_cast<int>(raw[3 * b + 2]),
                                            static_cast<int>(slice), static_cast<int>(tile & 0xffffu),
                                            static_cast<int>(tile >> 16)});
      }
    }
  }

  // nvJPEG on first use; a failure to load or initialise is recorded once and the CPU encoder used instead.
  bool gpuJpegReady() {
    if (jpegTried_) return jpegApi_ != nullptr;
    jpegTried_ = true;
    const char* why = nullptr;
    const nvjpeg::Api* api = nvjpeg::loadApi(&why);
    if (!api) {
      jpegWhy_ = why;
      return false;
    }
    UNVEIL_CUDA_CHECK(cudaSetDevice(device_));
    const nvjpeg::Stream stream = reinterpret_cast<nvjpeg::Stream>(stream_);
    if (api->createSimple(&jpegHandle_) != nvjpeg::kStatusSuccess ||
        api->encoderStateCreate(jpegHandle_, &jpegState_, stream) != nvjpeg::kStatusSuccess ||
        api->encoderParamsCreate(jpegHandle_, &jpegParams_, stream) != nvjpeg::kStatusSuccess) {
      jpegWhy_ = "nvJPEG loaded but could not create its encoder";
      return false;
    }
    jpegApi_ = api;
    return true;
  }

  static void checkJpeg(nvjpeg::Status status, const char* call) {
    if (status != nvjpeg::kStatusSuccess) {
      throw BackendError(std::string("nvjpeg") + call + " failed with status " + std::to_string(status));
    }
  }

  std::shared_ptr<DeviceVolumeStore> store_;
  int device_;
  std::shared_ptr<const DeviceVolume> inFlight_;  // the volume of the frame on the stream
  // The render kernel's shape where a benchmark set one (setLaunchShape); otherwise cudaShapeForFrame's.
  std::optional<CudaLaunchShape> chosenShape_;
  // The clear-cell distances of the cellDistances kernel's frames, for the transfer function and the lens's focus one.
  DeviceCellDistances cellDistances_, focusCellDistances_;
  // The frame's tiles in order (longestFirst), made on the card.
  CudaTileOrder tileOrderer_;
  DeviceBuffer<std::uint32_t> tileOrder_;
  // Block times (a benchmark's recordBlockTimes): where the launched slices' blocks are in the buffer.
  struct BlockRecord {
    std::vector<std::size_t> firstTile;  // slice i's blocks are [firstTile[i], firstTile[i + 1])
    bool ordered = false;
    int tilesX = 0;
    std::size_t slicesLaunched = 0;
  };
  bool recordBlockTimes_ = false;
  BlockRecord blockRecord_;
  DeviceBuffer<unsigned long long> blockTimesDevice_;
  std::vector<CudaBlockTime> blockTimes_;
  cudaStream_t stream_ = nullptr;
  cudaEvent_t start_ = nullptr, stop_ = nullptr;
  cudaEvent_t sliceDone_[kSlicesInFlight] = {};
  std::uint64_t framePixels_ = 0;  // pixels of the slices launched for the frame on the stream
  unsigned long long* sampleCount_ = nullptr;
  MirroredTable<Vec4f> lut_, focusLut_;
  MirroredTable<std::uint8_t> occupied_, focusOccupied_;
  DeviceBuffer<uchar4> output_;
  DeviceBuffer<unsigned char> rgb_;
  PinnedBuffer<uchar4> pinned_;
  PinnedBuffer<unsigned char> jpegHost_;
  PinnedBuffer<unsigned long long> counts_;
  cudaEvent_t encoded_ = nullptr;
  bool jpegTried_ = false;
  const nvjpeg::Api* jpegApi_ = nullptr;
  nvjpeg::Handle jpegHandle_ = nullptr;
  nvjpeg::EncoderState jpegState_ = nullptr;
  nvjpeg::EncoderParams jpegParams_ = nullptr;
  std::string jpegWhy_;
  std::unique_ptr<CudaLensPathSolver> lensPath_;
};

}  // namespace

int cudaDeviceCount() {
  int count = 0;
  if (cudaGetDeviceCount(&count) != cudaSuccess) {
    cudaGetLastError();  // clear the sticky "no device" status
    return 0;
  }
  return count;
}

bool cudaBackendAvailable() { return cudaDeviceCount() > 0; }

std::unique_ptr<RenderBackend> makeCudaBackend(int device, std::uint64_t volumeBudgetBytes, GradientMode gradients) {
  return std::make_unique<CudaBackend>(std::make_shared<DeviceVolumeStore>(device, volumeBudgetBytes, gradients));
}

std::vector<std::unique_ptr<RenderBackend>> makeCudaBackends(int device, int contexts, std::uint64_t volumeBudgetBytes,
                                                             GradientMode gradients) {
  if (contexts < 1) throw BackendError("a GPU needs at least one render context");
  const auto store = std::make_shared<DeviceVolumeStore>(device, volumeBudgetBytes, gradients);
  std::vector<std::unique_ptr<RenderBackend>> backends;
  for (int i = 0; i < contexts; ++i) backends.push_back(std::make_unique<CudaBackend>(store));
  return backends;
}

TextureFetchRate measureTextureFetchRate(const LoadedVolume& volume, int device, int width, int height, int stepsPerRay) {
  CudaBackend backend(std::make_shared<DeviceVolumeStore>(device, 0, GradientMode::kCentralDifferences));
  const cudaTextureObject_t texture = backend.textureOf(volume);
  float* sink = nullptr;
  UNVEIL_CUDA_CHECK(cudaMalloc(&sink, sizeof(float)));
  const Vec3i d = volume.volume.dims();
  const Vec3f dims{static_cast<float>(d.x), static_cast<float>(d.y), static_cast<float>(d.z)};
  const dim3 block(kBlockX, kBlockY);
  const dim3 grid(static_cast<unsigned>((width + kBlockX - 1) / kBlockX), static_cast<unsigned>((height + kBlockY - 1) / kBlockY));
  cudaEvent_t a, b;
  UNVEIL_CUDA_CHECK(cudaEventCreate(&a));
  UNVEIL_CUDA_CHECK(cudaEventCreate(&b));
  for (int i = 0; i < 3; ++i) fetchKernel<<<grid, block>>>(texture, dims, width, height, stepsPerRay, sink);
  UNVEIL_CUDA_CHECK(cudaGetLastError());
  constexpr int kRepeats = 20;
  UNVEIL_CUDA_CHECK(cudaEventRecord(a));
  for (int i = 0; i < kRepeats; ++i) fetchKernel<<<grid, block>>>(texture, dims, width, height, stepsPerRay, sink);
  UNVEIL_CUDA_CHECK(cudaEventRecord(b));
  UNVEIL_CUDA_CHECK(cudaEventSynchronize(b));
  float ms = 0.f;
  UNVEIL_CUDA_CHECK(cudaEventElapsedTime(&ms, a, b));
  cudaEventDestroy(a);
  cudaEventDestroy(b);
  cudaFree(sink);
  TextureFetchRate r;
  r.fetches = static_cast<double>(width) * height * stepsPerRay * kRepeats;
  r.milliseconds = ms / kRepeats;
  r.fetchesPerSecond = r.fetches / (ms * 1e-3);
  return r;
}

CudaKernelInfo setCudaLaunchShape(RenderBackend& backend, const CudaLaunchShape& shape) {
  CudaBackend* cuda = dynamic_cast<CudaBackend*>(&backend);
  if (!cuda) throw BackendError("launch shapes apply to the CUDA backend only, not " + backend.name());
  return cuda->setLaunchShape(shape);
}

void clearCudaLaunchShape(RenderBackend& backend) {
  CudaBackend* cuda = dynamic_cast<CudaBackend*>(&backend);
  if (!cuda) throw BackendError("launch shapes apply to the CUDA backend only, not " + backend.name());
  cuda->clearLaunchShape();
}

void recordCudaBlockTimes(RenderBackend& backend, bool on) {
  CudaBackend* cuda = dynamic_cast<CudaBackend*>(&backend);
  if (!cuda) throw BackendError("block times apply to the CUDA backend only, not " + backend.name());
  cuda->recordBlockTimes(on);
}

std::vector<CudaBlockTime> lastCudaBlockTimes(const RenderBackend& backend) {
  const CudaBackend* cuda = dynamic_cast<const CudaBackend*>(&backend);
  if (!cuda) throw BackendError("block times apply to the CUDA backend only, not " + backend.name());
  return cuda->lastBlockTimes();
}

std::vector<CudaPathTiming> timeLensPathGrid(const LoadedVolume& volume, int device, const LensPathGridProblem& problem,
                                             int repeats, LensPathGridField& field) {
  CudaBackend backend(std::make_shared<DeviceVolumeStore>(device, 0, GradientMode::kCentralDifferences));
  backend.addVolume(volume);
  std::vector<CudaPathTiming> timings;
  for (int i = 0; i < repeats; ++i) {
    field = backend.solveLensPathGrid(volume, problem);
    timings.push_back(backend.lastLensPathTiming());
  }
  return timings;
}

}  // namespace unveil
