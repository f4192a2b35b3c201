// Measurements of the card itself, for the benchmarks: the trilinear texture-fetch ceiling.
#pragma once

#include "render/backend.h"

namespace unveil {

struct TextureFetchRate {
  double fetchesPerSecond = 0.0;
  double milliseconds = 0.0;
  double fetches = 0.0;
};

// Trilinear fetches per second from the volume's texture on `device`, with coherent access (each thread walks
// a short ray, neighbouring threads neighbouring rays), as a ray marcher reads.
TextureFetchRate measureTextureFetchRate(const LoadedVolume& volume, int device, int width, int height, int stepsPerRay);

}  // namespace unveil
