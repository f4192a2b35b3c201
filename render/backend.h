// Backend-neutral rendering: volumes registered once, frames rendered by the CPU or the CUDA backend.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "render/frame.h"
#include "render/image/image.h"
#include "render/lens/lens_path.h"
#include "render/volume/loaded_volume.h"

namespace unveil {

// Raised when a backend cannot take a volume or run a frame (out of device memory, a failed CUDA call).
class BackendError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct RenderStats {
  double renderMs = 0.0;
  std::uint64_t samples = 0;    // volume samples taken
  std::uint64_t gradients = 0;  // gradient evaluations (each six more fetches with central differences)
  std::uint64_t fetches() const { return samples + 6 * gradients; }
};

// A rendered frame as encoded bytes on the host, with where the time went. The one image result: sessions,
// REST renders and the command line all pass this on as it is.
struct EncodedImage {
  std::vector<std::uint8_t> bytes;
  ImageFormat format = ImageFormat::kJpeg;
  int width = 0;
  int height = 0;
  RenderStats stats;
  double encodeMs = 0.0;
  std::string encoder;  // "turbojpeg", "nvjpeg" or "png"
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
  // Backends that name the same memory domain ("cuda:0") share their resident volumes: adding a volume to one
  // makes it resident for all, and its bytes count once. residentBytes and freeDeviceBytes may be called while
  // another thread renders on the backend.
  virtual std::string memoryDomain() const { return name(); }
  // The device's free memory (for placing sessions on the least loaded card); 0 when not applicable.
  virtual std::uint64_t freeDeviceBytes() const { return 0; }
  // Renders a frame prepared for the volume into `out`. One call at a time per backend instance.
  virtual RenderStats render(const LoadedVolume& volume, const PreparedFrame& frame, ImageRgba8& out) = 0;
  // Renders and encodes to JPEG. The base version renders into `scratch` and encodes with `cpuEncoder`
  // (TurboJPEG); the CUDA backend encodes on the card with nvJPEG when it can, so only the bitstream crosses PCIe.
  virtual EncodedImage renderJpeg(const LoadedVolume& volume, const PreparedFrame& frame, const JpegSettings& settings,
                                  JpegEncoder& cpuEncoder, ImageRgba8& scratch);
  // The encoder renderJpeg uses, and why it is not the GPU's when it is not (empty otherwise).
  virtual std::string jpegEncoderName() const { return "turbojpeg"; }
  virtual std::string jpegFallbackReason() const { return "the CPU backend encodes with TurboJPEG"; }
  // Solves the lens path search's grid (render/lens/lens_path_grid.h) where the volume is resident: on the host
  // here (solveLensPathGridCpu), on the card in the CUDA backend; both give the same field on every cell a
  // cheapest path may use. One call at a time per backend instance, and not during a render on the same one.
  virtual LensPathGridField solveLensPathGrid(const LoadedVolume& volume, const LensPathGridProblem& problem);
};

// A solver for chooseLensPath that runs on `backend` for `volume` (both must outlive it).
LensPathGridSolver lensPathGridSolverOn(RenderBackend& backend, const LoadedVolume& volume);

// Renders and encodes in the format asked for: JPEG through the backend's renderJpeg, PNG by rendering into
// `scratch` and encoding on the host.
EncodedImage renderEncoded(RenderBackend& backend, const LoadedVolume& volume, const PreparedFrame& frame,
                           ImageFormat format, const JpegSettings& settings, JpegEncoder& cpuEncoder,
                           ImageRgba8& scratch);

// How shading gets its normals: central differences (six fetches, no memory) or a precomputed normal volume
// (one interpolated read, four bytes per voxel). bench/RESULTS.md has the comparisons.
enum class GradientMode { kCentralDifferences, kPrecomputed };

// The CPU shades with precomputed normals by default: central differences cost it several times more per
// shaded sample, where the GPU's texture units make them cheap.
std::unique_ptr<RenderBackend> makeCpuBackend(int threadCount = 0,
                                              GradientMode gradients = GradientMode::kPrecomputed);

// True when this build has the CUDA backend and a device is present.
bool cudaBackendAvailable();
int cudaDeviceCount();

// Throws BackendError when CUDA is not built in or the device cannot be used. volumeBudgetBytes bounds the GPU
// memory that resident volumes may take (0: whatever the card has free, less a reserve).
std::unique_ptr<RenderBackend> makeCudaBackend(int device = 0, std::uint64_t volumeBudgetBytes = 0,
                                               GradientMode gradients = GradientMode::kCentralDifferences);
// `contexts` render contexts on one device, each with its own stream, buffers and JPEG encoder, sharing one set of
// resident volumes (and one volume budget), so that several workers can keep the card busy between their
// CPU-side steps.
std::vector<std::unique_ptr<RenderBackend>> makeCudaBackends(int device, int contexts,
                                                             std::uint64_t volumeBudgetBytes = 0,
                                                             GradientMode gradients = GradientMode::kCentralDifferences);

}  // namespace unveil
