// The CPU backend: the per-pixel core run over all cores in tiles; the reference for every other backend.
#pragma once

#include <cstdint>
#include <vector>

#include "render/backend.h"
#include "render/cpu/thread_pool.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/volume/normal_volume.h"
#include "render/volume/skip_grid.h"
#include "render/volume/volume.h"

namespace unveil {

// What the CPU renderer may use of a volume beyond its voxels (null: not used).
struct CpuVolumeTables {
  // clearCellDistances for the frame's transfer function and the lens's (null: the frame's), used when the frame
  // skips empty space: clear cells are passed without fetching them; the image is the same either way.
  const std::vector<std::uint8_t>* clearDistances = nullptr;
  const std::vector<std::uint8_t>* focusClearDistances = nullptr;
  // computeUnitNormals: shading reads interpolated normals instead of taking central differences.
  const std::vector<PackedNormal>* normals = nullptr;
};

// Which compiled form of the per-pixel code runs: the best this processor supports (on x86-64 with AVX2 and
// FMA, a copy built for x86-64-v3), or the portable one every machine runs. Both give the same images up to
// rounding; tests compare them.
enum class CpuCodePath { kBest, kPortable };

class CpuRenderer {
 public:
  static constexpr int kTilePx = 16;
  explicit CpuRenderer(int threadCount = 0, CpuCodePath path = CpuCodePath::kBest)
      : pool_(threadCount), path_(path) {}

  int threadCount() const { return pool_.threadCount(); }
  // Renders the rows `rows` of `frame` (prepared for `volume`) into the same rows of `out`, resized to the frame's
  // camera size when it has another size. Deterministic, and each pixel the same whatever the band. Looks at
  // `control` before each tile and throws RenderCancelled (render/backend.h) once it says to stop, after the
  // tiles begun have finished; std::invalid_argument for rows outside the frame.
  RenderStats render(const Volume& volume, const PreparedFrame& frame, ImageRgba8& out,
                     const CpuVolumeTables& tables = {}, RowBand rows = {},
                     const RenderControl& control = RenderControl::none());

 private:
  ThreadPool pool_;
  CpuCodePath path_;
};

}  // namespace unveil
