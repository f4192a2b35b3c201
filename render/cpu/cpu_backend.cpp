// The CPU implementation of RenderBackend.
#include "render/backend.h"

#include "render/cpu/cpu_renderer.h"

namespace unveil {

namespace {
class CpuBackend final : public RenderBackend {
 public:
  CpuBackend(int threads, GradientMode gradients) : renderer_(threads), gradients_(gradients) {}
  std::string name() const override { return "cpu"; }
  void addVolume(const LoadedVolume&) override {}
  void removeVolume(const LoadedVolume&) override {}
  std::uint64_t residentBytes(const LoadedVolume&) const override { return 0; }
  RenderStats renderRows(const LoadedVolume& volume, const PreparedFrame& frame, RowBand rows, ImageRgba8& out,
                         const RenderControl& control) override {
    const FrameTables t = tablesOf(volume, frame);
    return renderer_.render(volume.volume, frame, out, t.tables, rows, control);
  }

  void prepareTables(const LoadedVolume& volume, const PreparedFrame& frame) override { (void)tablesOf(volume, frame); }

 private:
  // The tables a frame renders with, built where they are not yet (only those built already for a frame that does
  // not wait for them); the distance tables held while the frame is.
  struct FrameTables {
    CpuVolumeTables tables;
    std::shared_ptr<const std::vector<std::uint8_t>> distances, focusDistances;
  };
  FrameTables tablesOf(const LoadedVolume& volume, const PreparedFrame& frame) const {
    FrameTables t;
    const RenderParams& p = frame.params;
    const int level = clearCellLevel(p.transferFunction.visibleFrom);
    const int focusLevel = clearCellLevel(p.focusTransferFunction.visibleFrom);
    const bool distancesReady =
        frame.waitsForTables || (volume.clearDistancesBuilt(level) && volume.clearDistancesBuilt(focusLevel));
    if (p.skip.enabled && distancesReady) {
      // A lens without a transfer function of its own has the frame's level, and so the same cached table.
      t.distances = volume.clearDistances(level);
      t.focusDistances = volume.clearDistances(focusLevel);
      t.tables.clearDistances = t.distances.get();
      t.tables.focusClearDistances = t.focusDistances.get();
    }
    if (gradients_ == GradientMode::kPrecomputed && frameShades(frame.params) &&
        (frame.waitsForTables || volume.unitNormalsBuilt())) {
      t.tables.normals = &volume.unitNormals();
    }
    return t;
  }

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

}  // namespace unveil
