// What every backend shares: the host-encoded JPEG and PNG paths; CUDA entry points report absence when the build
// has no CUDA.
#include "render/backend.h"

#include <chrono>

namespace unveil {

namespace {
double msSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}
}  // namespace

const RenderControl& RenderControl::none() {
  static const RenderControl never;
  return never;
}

namespace {
const char* stopWords(RenderStop reason) {
  switch (reason) {
    case RenderStop::kCancelled: return "render cancelled";
    case RenderStop::kDeadline: return "render stopped at its deadline";
    case RenderStop::kNone: break;
  }
  return "render stopped";
}
}  // namespace

RenderCancelled::RenderCancelled(RenderStop reason, const RenderStats& done)
    : std::runtime_error(std::string(stopWords(reason)) + " after " + std::to_string(done.pixels) + " pixels"),
      reason_(reason),
      done_(done) {}

EncodedImage encodeOnHost(const ImageRgba8& image, ImageFormat format, const JpegSettings& settings,
                          JpegEncoder& cpuEncoder, const RenderStats& stats) {
  EncodedImage out;
  out.format = format;
  out.stats = stats;
  const auto start = std::chrono::steady_clock::now();
  if (format == ImageFormat::kJpeg) {
    out.bytes = cpuEncoder.encode(image, settings);
    out.encoder = "turbojpeg";
  } else {
    out.bytes = encodePng(image);
    out.encoder = "png";
  }
  out.encodeMs = msSince(start);
  out.width = image.width;
  out.height = image.height;
  return out;
}

EncodedImage RenderBackend::renderJpegFrame(const LoadedVolume& volume, const PreparedFrame& frame,
                                            const JpegSettings& settings, JpegEncoder& cpuEncoder,
                                            ImageRgba8& scratch, const RenderControl& control) {
  const RenderStats stats = render(volume, frame, scratch, control);
  return encodeOnHost(scratch, ImageFormat::kJpeg, settings, cpuEncoder, stats);
}

LensPathGridField RenderBackend::solveLensPathGrid(const LoadedVolume& volume, const LensPathGridProblem& problem) {
  return solveLensPathGridCpu(volume.volume, problem);
}

namespace {

class HostLensPathContext final : public LensPathContext {
 public:
  LensPathGridField solve(const LoadedVolume& volume, const LensPathGridProblem& problem) override {
    return solveLensPathGridCpu(volume.volume, problem);
  }
};

}  // namespace

std::unique_ptr<LensPathContext> RenderBackend::makeLensPathContext() const {
  return std::make_unique<HostLensPathContext>();
}

LensPathGridSolver lensPathGridSolverOn(RenderBackend& backend, const LoadedVolume& volume) {
  return [&backend, &volume](const LensPathGridProblem& problem) { return backend.solveLensPathGrid(volume, problem); };
}

EncodedImage renderEncoded(RenderBackend& backend, const LoadedVolume& volume, const PreparedFrame& frame,
                           ImageFormat format, const JpegSettings& settings, JpegEncoder& cpuEncoder,
                           ImageRgba8& scratch, const RenderControl& control) {
  if (format == ImageFormat::kJpeg) return backend.renderJpeg(volume, frame, settings, cpuEncoder, scratch, control);
  const RenderStats stats = backend.render(volume, frame, scratch, control);
  return encodeOnHost(scratch, format, settings, cpuEncoder, stats);
}

#if !defined(UNVEIL_HAVE_CUDA)
bool cudaBackendAvailable() { return false; }
int cudaDeviceCount() { return 0; }
std::unique_ptr<RenderBackend> makeCudaBackend(int, std::uint64_t, GradientMode) {
  throw BackendError("this build of unveil has no CUDA backend (built without nvcc)");
}
std::vector<std::unique_ptr<RenderBackend>> makeCudaBackends(int, int, std::uint64_t, GradientMode) {
  throw BackendError("this build of unveil has no CUDA backend (built without nvcc)");
}
#endif

}  // namespace unveil
