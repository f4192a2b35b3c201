// One frame from a view to encoded bytes (prepare -> render -> encode), and a session's frame behind its header:
// the one path that WebSocket sessions, REST renders and `unveil render` share.
#pragma once

#include <cstdint>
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
class FrameWorkError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Prepares `view` for the volume (a lens with automatic values is resolved here; a resolved one is taken as it
// is), renders it and encodes it. Throws FrameError for a view that cannot be rendered, BackendError and
// ImageError for failures of the backend or the encoder, FrameWorkError for a frame beyond the budget's work and
// RenderCancelled for one stopped at the budget's deadline.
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

// Frames whose pixels are hashed are rendered on the host side of the backend and encoded there, so that the
// hash covers exactly the pixels the JPEG was made from.
SessionFrame renderSessionFrame(FrameTools& tools, const FramePlan& plan, const FrameBudget& budget = {});

}  // namespace unveil::session
