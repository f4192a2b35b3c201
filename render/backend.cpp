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

EncodedImage RenderBackend::renderJpeg(const LoadedVolume& volume, const PreparedFrame& frame,
                                       const JpegSettings& settings, JpegEncoder& cpuEncoder, ImageRgba8& scratch) {
  EncodedImage out;
  out.stats = render(volume, frame, scratch);
  const auto start = std::chrono::steady_clock::now();
  out.bytes = cpuEncoder.encode(scratch, settings);
  out.encodeMs = msSince(start);
  out.width = scratch.width;
  out.height = scratch.height;
  out.encoder = "turbojpeg";
  return out;
}

LensPathGridField RenderBackend::solveLensPathGrid(const LoadedVolume& volume, const LensPathGridProblem& problem) {
  return solveLensPathGridCpu(volume.volume, problem);
}

LensPathGridSolver lensPathGridSolverOn(RenderBackend& backend, const LoadedVolume& volume) {
  return [&backend, &volume](const LensPathGridProblem& problem) { return backend.solveLensPathGrid(volume, problem); };
}

EncodedImage renderEncoded(RenderBackend& backend, const LoadedVolume& volume, const PreparedFrame& frame,
                           ImageFormat format, const JpegSettings& settings, JpegEncoder& cpuEncoder,
                           ImageRgba8& scratch) {
  if (format == ImageFormat::kJpeg) return backend.renderJpeg(volume, frame, settings, cpuEncoder, scratch);
  EncodedImage out;
  out.format = ImageFormat::kPng;
  out.stats = backend.render(volume, frame, scratch);
  const auto start = std::chrono::steady_clock::now();
  out.bytes = encodePng(scratch);
  out.encodeMs = msSince(start);
  out.width = scratch.width;
  out.height = scratch.height;
  out.encoder = "png";
  return out;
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
