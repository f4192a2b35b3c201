// The normalisation of raw density to [0, 1], shared by the CPU rasteriser and the CUDA kernels.
#pragma once

#include <math.h>

#include "render/core/host_device.h"

namespace unveil::vector {

// mode: 0 none (raw), 1 linear (v / max), 2 log (log(1 + v / floor) / log(1 + max / floor)).
UNVEIL_HD float normalizedDensity(float v, float maxValue, int mode, float floorValue) {
  v = v > 0.f ? v : 0.f;  // float rounding in the passes and transforms can leave tiny negatives
  if (mode == 0) return v;
  if (!(maxValue > 0.f)) return 0.f;
  if (mode == 1) return v / maxValue;
  return log1pf(v / floorValue) / log1pf(maxValue / floorValue);
}

}  // namespace unveil::vector
