// The CPU backend: the per-pixel core run over all cores in tiles; the reference for every other backend.
#pragma once

#include <cstdint>

#include "render/cpu/thread_pool.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/volume.h"

namespace unveil {

struct RenderStats {
  double renderMs = 0.0;
  std::uint64_t samples = 0;    // volume samples taken
  std::uint64_t gradients = 0;  // gradient evaluations (each six more fetches with central differences)
  std::uint64_t fetches() const { return samples + 6 * gradients; }
};

class CpuRenderer {
 public:
  static constexpr int kTilePx = 16;
  explicit CpuRenderer(int threadCount = 0) : pool_(threadCount) {}

  int threadCount() const { return pool_.threadCount(); }
  // Renders `frame` (prepared for `volume`) into `out`, resized to the frame's camera size. Deterministic.
  RenderStats render(const Volume& volume, const PreparedFrame& frame, ImageRgba8& out);

 private:
  ThreadPool pool_;
};

}  // namespace unveil
