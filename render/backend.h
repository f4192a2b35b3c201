// Backend-neutral rendering: volumes registered once, frames rendered by the CPU or the CUDA backend.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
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
  std::uint64_t pixels = 0;     // pixels rendered (fewer than the band's when the render was stopped)
  std::uint64_t fetches() const { return samples + 6 * gradients; }
  // The work of several bands of one frame, added up.
  RenderStats& operator+=(const RenderStats& other) {
    renderMs += other.renderMs;
    samples += other.samples;
    gradients += other.gradients;
    pixels += other.pixels;
    return *this;
  }
};

// Why a render stopped before its end.
enum class RenderStop { kNone, kCancelled, kDeadline };

// What a caller may do to a render in flight: cancel it from any thread, or give it a deadline beforehand. The
// backends look at it before each piece of work (CPU: each tile; CUDA: each launch of a slice of rows), so a
// render stops within a tile's or a slice's time of being told; a piece begun runs to its end.
struct RenderControl {
  std::atomic<bool> cancelRequested{false};  // set from any thread
  std::optional<std::chrono::steady_clock::time_point> deadline;  // set before the render starts

  void cancel() { cancelRequested.store(true, std::memory_order_relaxed); }
  // kCancelled once cancelled, else kDeadline once the deadline has passed, else kNone.
  RenderStop stopReason() const {
    if (cancelRequested.load(std::memory_order_relaxed)) return RenderStop::kCancelled;
    if (deadline && std::chrono::steady_clock::now() >= *deadline) return RenderStop::kDeadline;
    return RenderStop::kNone;
  }
  // A control that never stops a render: what callers that pass none get.
  static const RenderControl& none();
};

// Thrown by a render that its RenderControl stopped: the image is incomplete (rows already rendered hold their
// final values, the others are unspecified). done() is the work it did until then. The backend is ready for the
// next frame.
class RenderCancelled : public std::runtime_error {
 public:
  RenderCancelled(RenderStop reason, const RenderStats& done);
  RenderStop reason() const { return reason_; }
  const RenderStats& done() const { return done_; }

 private:
  RenderStop reason_;
  RenderStats done_;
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

// Solves lens path grids beside a backend's renders (RenderBackend::makeLensPathContext), for the lens path
// workers of a server: on the card with a stream of its own (CUDA), or on the host. One call at a time.
class LensPathContext {
 public:
  virtual ~LensPathContext() = default;
  // As RenderBackend::solveLensPathGrid. Throws BackendError when the volume is not resident in the context's
  // memory domain (it is never uploaded here) or a device call fails.
  virtual LensPathGridField solve(const LoadedVolume& volume, const LensPathGridProblem& problem) = 0;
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
  // Renders the rows `rows` of a frame prepared for the volume into the same rows of `out`, which is first resized
  // to the frame's size when it has another; its other rows are left as they are. Every row comes out bit for bit
  // as in a render of the whole frame, so that a frame may be rendered band by band into one image (the stats of
  // the bands add up to the whole frame's). Throws std::invalid_argument for rows outside the frame, and
  // RenderCancelled when `control` stops the render. One call at a time per backend instance.
  virtual RenderStats renderRows(const LoadedVolume& volume, const PreparedFrame& frame, RowBand rows,
                                 ImageRgba8& out, const RenderControl& control) = 0;
  // The whole frame into `out`.
  RenderStats render(const LoadedVolume& volume, const PreparedFrame& frame, ImageRgba8& out,
                     const RenderControl& control = RenderControl::none()) {
    return renderRows(volume, frame, RowBand{}, out, control);
  }
  // Renders the whole frame and encodes it to JPEG (renderJpegFrame). Throws RenderCancelled as renderRows does.
  EncodedImage renderJpeg(const LoadedVolume& volume, const PreparedFrame& frame, const JpegSettings& settings,
                          JpegEncoder& cpuEncoder, ImageRgba8& scratch,
                          const RenderControl& control = RenderControl::none()) {
    return renderJpegFrame(volume, frame, settings, cpuEncoder, scratch, control);
  }
  // Builds now what a render of `frame` would build on its first use (the CPU's tables of the volume: normals, cell
  // distances for the frame's transfer function), so that the first frame does not wait for them: for a volume
  // loaded ahead of its user. Safe beside renders of the volume on any thread; nothing on a backend without such
  // tables.
  virtual void prepareTables(const LoadedVolume& volume, const PreparedFrame& frame) {
    (void)volume;
    (void)frame;
  }
  // The encoder renderJpeg uses, and why it is not the GPU's when it is not (empty otherwise).
  virtual std::string jpegEncoderName() const { return "turbojpeg"; }
  virtual std::string jpegFallbackReason() const { return "the CPU backend encodes with TurboJPEG"; }
  // Solves the lens path search's grid (render/lens/lens_path_grid.h) where the volume is resident: on the host
  // here (solveLensPathGridCpu), on the card in the CUDA backend; both give the same field on every cell a
  // cheapest path may use. One call at a time per backend instance, and not during a render on the same one.
  virtual LensPathGridField solveLensPathGrid(const LoadedVolume& volume, const LensPathGridProblem& problem);
  // A context that solves as solveLensPathGrid does, for the volumes resident in this backend's memory domain,
  // while this backend renders on another thread (the host's solver here; its own stream on the card in the
  // CUDA backend). May be called while the backend renders.
  virtual std::unique_ptr<LensPathContext> makeLensPathContext() const;

 protected:
  // renderJpeg's work. The base version renders into `scratch` and encodes with `cpuEncoder` (TurboJPEG); the CUDA
  // backend encodes on the card with nvJPEG when it can, so only the bitstream crosses PCIe.
  virtual EncodedImage renderJpegFrame(const LoadedVolume& volume, const PreparedFrame& frame,
                                       const JpegSettings& settings, JpegEncoder& cpuEncoder, ImageRgba8& scratch,
                                       const RenderControl& control);
};

// A solver for chooseLensPath that runs on `backend` for `volume` (both must outlive it).
LensPathGridSolver lensPathGridSolverOn(RenderBackend& backend, const LoadedVolume& volume);

// Renders and encodes in the format asked for: JPEG through the backend's renderJpeg, PNG by rendering into
// `scratch` and encoding on the host.
EncodedImage renderEncoded(RenderBackend& backend, const LoadedVolume& volume, const PreparedFrame& frame,
                           ImageFormat format, const JpegSettings& settings, JpegEncoder& cpuEncoder,
                           ImageRgba8& scratch, const RenderControl& control = RenderControl::none());

// Encodes an image rendered on the host (for instance band by band with renderRows) as JPEG with `cpuEncoder` or
// as PNG, with the render's stats: the encoding step of renderEncoded on its own.
EncodedImage encodeOnHost(const ImageRgba8& image, ImageFormat format, const JpegSettings& settings,
                          JpegEncoder& cpuEncoder, const RenderStats& stats);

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

// The CUDA backend launches a frame in slices of rows whose work bound (estimateRenderWork) is at most this, and
// looks at the render's RenderControl between launches. At the H100's rate without skipping (about 250 G
// samples/s, bench/RESULTS.md) a slice at its bound takes some 17 ms, and the bound is several times the real work,
// so a slice takes a few milliseconds: a 1080p frame of the 512^3 demo bag at the default step is one slice (its
// bound is 1.2e9 to 1.8e9 samples, with the lens), the same bag in 8K at the finest step (0.05 voxels) some sixty.
// A frame whose quickSampleBound is within it is launched at once, without the pass over its rows that cutting
// it takes (a fraction of a millisecond on the host at 1080p).
constexpr std::uint64_t kCudaSliceSampleBound = 1ull << 32;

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
