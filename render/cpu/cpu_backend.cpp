// The CPU implementation of RenderBackend; CUDA entry points report absence when the build has no CUDA.
#include "render/backend.h"

#include <chrono>

namespace unveil {

EncodedFrame RenderBackend::renderJpeg(const LoadedVolume& volume, const PreparedFrame& frame,
                                       const JpegSettings& settings, JpegEncoder& cpuEncoder, ImageRgba8& scratch) {
  EncodedFrame out;
  out.stats = render(volume, frame, scratch);
  const auto start = std::chrono::steady_clock::now();
  out.jpeg = cpuEncoder.encode(scratch, settings);
  out.encodeMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  out.width = scratch.width;
  out.height = scratch.height;
  out.encoder = "turbojpeg";
  return out;
}

namespace {
class CpuBackend final : public RenderBackend {
 public:
  CpuBackend(int threads, GradientMode gradients) : renderer_(threads), gradients_(gradients) {}
  std::string name() const override { return "cpu"; }
  void addVolume(const LoadedVolume&) override {}
  void removeVolume(const LoadedVolume&) override {}
  std::uint64_t residentBytes(const LoadedVolume&) const override { return 0; }
  RenderStats render(const LoadedVolume& volume, const PreparedFrame& frame, ImageRgba8& out) override {
    CpuVolumeTables tables;
    std::shared_ptr<const std::vector<std::uint8_t>> distances, focusDistances;
    const RenderParams& p = frame.params;
    if (p.skip.enabled) {
      // A lens without a transfer function of its own has the frame's level, and so the same cached table.
      distances = volume.clearDistances(clearCellLevel(p.transferFunction.visibleFrom));
      focusDistances = volume.clearDistances(clearCellLevel(p.focusTransferFunction.visibleFrom));
      tables.clearDistances = distances.get();
      tables.focusClearDistances = focusDistances.get();
    }
    if (gradients_ == GradientMode::kPrecomputed && frameShades(frame.params)) tables.normals = &volume.unitNormals();
    return renderer_.render(volume.volume, frame, out, tables);
  }

 private:
  static bool frameShades(const RenderParams& p) {
    return p.shading.enabled != 0 || (p.lens.enabled != 0 && p.lens.useFocusShading != 0 && p.focusShading.enabled != 0);
  }

  CpuRenderer renderer_;
  GradientMode gradients_;
};
}  // namespace

std::unique_ptr<RenderBackend> makeCpuBackend(int threadCount, GradientMode gradients) {
  return std::make_unique<CpuBackend>(threadCount, gradients);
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
