// The per-voxel rule of compositing a projected threat over a bag, shared by the CPU and the CUDA paths so that
// both give the same bits: the denser of bag and threat wins, the threat's edge voxels blend by their coverage.
#pragma once

#include <cmath>
#include <cstdint>

#include "render/core/host_device.h"

namespace unveil {

// Coverage is stored as 0..kFullCoverage (one byte).
inline constexpr unsigned kFullCoverage = 255u;

// Integer bags (uint8, uint16): exact integer arithmetic, rounded to nearest.
UNVEIL_HD unsigned compositeUnsigned(unsigned bag, unsigned threat, unsigned coverage) {
  if (coverage == 0u || bag >= threat) return bag;
  return (bag * (kFullCoverage - coverage) + threat * coverage + kFullCoverage / 2u) / kFullCoverage;
}

// Float bags: bag + (threat - bag) * coverage / 255 in double with one fused multiply-add, which rounds the same on
// the host and the device (a plain multiply and add may be fused on one and not on the other).
UNVEIL_HD float compositeFloat(float bag, float threat, unsigned coverage) {
  if (coverage == 0u || !(bag < threat)) return bag;
  if (coverage == kFullCoverage) return threat;
  const double w = static_cast<double>(coverage) / static_cast<double>(kFullCoverage);
  const double b = static_cast<double>(bag);
#if defined(__CUDA_ARCH__)
  return static_cast<float>(fma(static_cast<double>(threat) - b, w, b));
#else
  return static_cast<float>(std::fma(static_cast<double>(threat) - b, w, b));
#endif
}

}  // namespace unveil
