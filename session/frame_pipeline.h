// One frame from a view to encoded bytes (prepare -> budget -> render -> encode), and a session's frame behind its
// header: the one path that WebSocket sessions, their still frames for the audit trail, REST renders and
// `unveil render` share.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "render/backend.h"
#include "render/image/image.h"
#include "render/view/render_view.h"
#include "render/volume/loaded_volume.h"
#include "session/service_limits.h"
#include "session/session_controller.h"

namespace unveil::session {

// What rendering a frame uses: a backend and, for the host-side encoders, a JPEG encoder and a scratch image
// reused between frames. Each render worker owns one; so does the command line.
struct FrameTools {
  RenderBackend& backend;
  JpegEncoder& jpeg;
  ImageRgba8& scratch;
};

// A frame refused before it started: its work bound (render/work_estimate.h) exceeds the budget's maxSamples.
// The message speaks of a session's frame; a caller with words of its own builds them from the two counts.
class FrameWorkError : public std::runtime_error {
 public:
  FrameWorkError(std::uint64_t samples, std::uint64_t maxSamples);
  std::uint64_t samples() const { return samples_; }
  std::uint64_t maxSamples() const { return maxSamples_; }

 private:
  std::uint64_t samples_;
  std::uint64_t maxSamples_;
};

// How a frame is rendered and encoded.
struct FrameOptions {
  ImageFormat format = ImageFormat::kJpeg;
  int jpegQuality = 0;
  // Refused beyond maxSamples (FrameWorkError) before it renders; its deadline counts from the frame's start,
  // preparation and any wait for a worker included.
  FrameBudget budget;
  // Also hash the RGBA pixels (pixelsSha256) the image is encoded from: such a frame is rendered and encoded on
  // the host side of the backend, so that the hash covers exactly the pixels the image was made from.
  bool hashPixels = false;
  // Above 0, the rows are rendered in bands of at most this many samples (splitRowsByWork), each a step of its
  // own, and encoded on the calling thread with an encoder of their own; a frame that fits one band is rendered
  // whole. 0: always whole.
  std::uint64_t bandSamples = 0;
  // False: rendered with the backend's per-volume tables built already, none built for it
  // (PreparedFrame::waitsForTables): the first frame of a session's volume just opened (FramePlan::waitsForTables).
  bool waitsForTables = true;
};

// Where a frame's steps run: the preparation (a lens with automatic values is resolved there, a bounded search),
// the render of the whole frame or of one band. The default runs each at once with the tools it was given (a
// session's frame in its turn on a worker, the command line); a REST render gives each step a turn of its own on a
// worker, so that waiting session frames go between them, and checks its caller between steps.
class FrameSteps {
 public:
  explicit FrameSteps(FrameTools* tools = nullptr) : tools_(tools) {}
  virtual ~FrameSteps() = default;
  FrameSteps(const FrameSteps&) = delete;
  FrameSteps& operator=(const FrameSteps&) = delete;

  // Runs `step` with a worker's tools.
  virtual void run(const std::function<void(FrameTools&)>& step) { step(*tools_); }
  // Before every step and before a banded frame is encoded: throws to stop the frame.
  virtual void checkpoint() {}
  // After each band of a banded frame.
  virtual void bandRendered() {}

 private:
  FrameTools* tools_;
};

// An encoded frame and what the options asked for beside it.
struct RenderedFrame {
  EncodedImage image;
  std::string pixelSha256;  // lowercase hex, when FrameOptions::hashPixels
};

// The frame pipeline: prepares `view` for the volume (a lens with automatic values is resolved; a resolved one is
// taken as it is), applies the budget, renders it (whole, or band by band) and encodes it. `control` stops it
// (cancelled from another thread, or at the budget's deadline, which is set here). Throws FrameError for a view
// that cannot be rendered, BackendError and ImageError for failures of the backend or the encoder, FrameWorkError
// for a frame beyond the budget's work, RenderCancelled for one stopped by `control`, and whatever `steps` throws.
RenderedFrame renderFrame(FrameSteps& steps, const LoadedVolume& volume, const RenderView& view,
                          const FrameOptions& options, RenderControl& control);

// The pipeline with every step at once on `tools`, for the image alone.
EncodedImage renderFrame(FrameTools& tools, const LoadedVolume& volume, const RenderView& view, ImageFormat format,
                         int jpegQuality, const FrameBudget& budget = {});

// Lowercase hex SHA-256 of an image's RGBA bytes, row by row: the pixel hash of the audit trail and of replays.
std::string pixelsSha256(const ImageRgba8& image);

// A session's frame as it goes on the socket: the binary frame header (PROTOCOL.md section 5) and the JPEG.
struct SessionFrame {
  std::shared_ptr<const std::vector<std::uint8_t>> message;
  double renderMs = 0.0;
  double encodeMs = 0.0;
  // Lowercase hex SHA-256 of the RGBA pixels, when the plan asked for it (hashPixels).
  std::string pixelSha256;
};

// The plan's frame through the pipeline (JPEG at the plan's quality, its pixels hashed when it asks), behind its
// header.
SessionFrame renderSessionFrame(FrameTools& tools, const FramePlan& plan, const FrameBudget& budget = {});

}  // namespace unveil::session
