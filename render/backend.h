// Backend-neutral rendering: volumes registered once, frames rendered by the CPU or the CUDA backend.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "render/cpu/cpu_renderer.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/skip_grid.h"
#include "render/volume.h"

namespace unveil {

// A volume with what every backend derives from it once. Immutable once built; shared between sessions.
struct LoadedVolume {
  LoadedVolume(std::string volumeId, Volume v) : id(std::move(volumeId)), volume(std::move(v)) {
    ranges = computeBrickRanges(volume);
  }
  std::string id;
  Volume volume;
  BrickRanges ranges;
};

// Raised when a backend cannot take a volume or run a frame (out of device memory, a failed CUDA call).
class BackendError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class RenderBackend {
 public:
  virtual ~RenderBackend() = default;
  virtual std::string name() const = 0;  // "cpu" or "cuda:N"
  // Makes the volume resident (a GPU upload); throws BackendError when it does not fit, leaving others in place.
  virtual void addVolume(const LoadedVolume& volume) = 0;
  virtual void removeVolume(const LoadedVolume& volume) = 0;
  // Bytes the backend holds for the volume beyond the host copy (GPU memory); 0 on the CPU.
  virtual std::uint64_t residentBytes(const LoadedVolume& volume) const = 0;
  // Renders a frame prepared for the volume into `out`. One call at a time per backend instance.
  virtual RenderStats render(const LoadedVolume& volume, const PreparedFrame& frame, ImageRgba8& out) = 0;
};

std::unique_ptr<RenderBackend> makeCpuBackend(int threadCount = 0);

// True when this build has the CUDA backend and a device is present.
bool cudaBackendAvailable();
int cudaDeviceCount();
// How shading gets its normals on the GPU: central differences (six fetches, no memory) or a precomputed
// normal volume (one fetch, four bytes per voxel). bench/RESULTS.md has the comparison.
enum class GradientMode { kCentralDifferences, kPrecomputed };

// Throws BackendError when CUDA is not built in or the device cannot be used. volumeBudgetBytes bounds the GPU
// memory that resident volumes may take (0: whatever the card has free, less a reserve).
std::unique_ptr<RenderBackend> makeCudaBackend(int device = 0, std::uint64_t volumeBudgetBytes = 0,
                                               GradientMode gradients = GradientMode::kCentralDifferences);

}  // namespace unveil
