// The CPU implementation of RenderBackend; CUDA entry points report absence when the build has no CUDA.
#include "render/backend.h"

namespace unveil {

namespace {
class CpuBackend final : public RenderBackend {
 public:
  explicit CpuBackend(int threads) : renderer_(threads) {}
  std::string name() const override { return "cpu"; }
  void addVolume(const LoadedVolume&) override {}
  void removeVolume(const LoadedVolume&) override {}
  std::uint64_t residentBytes(const LoadedVolume&) const override { return 0; }
  RenderStats render(const LoadedVolume& volume, const PreparedFrame& frame, ImageRgba8& out) override {
    return renderer_.render(volume.volume, frame, out);
  }

 private:
  CpuRenderer renderer_;
};
}  // namespace

std::unique_ptr<RenderBackend> makeCpuBackend(int threadCount) { return std::make_unique<CpuBackend>(threadCount); }

#if !defined(UNVEIL_HAVE_CUDA)
bool cudaBackendAvailable() { return false; }
int cudaDeviceCount() { return 0; }
std::unique_ptr<RenderBackend> makeCudaBackend(int, std::uint64_t, GradientMode) {
  throw BackendError("this build of unveil has no CUDA backend (built without nvcc)");
}
#endif

}  // namespace unveil
