// Measurements of the card itself, for the benchmarks: the trilinear texture-fetch ceiling, the lens path grid.
#pragma once

#include <vector>

#include "render/backend.h"
#include "render/cuda/lens_path_cuda.h"

namespace unveil {

struct TextureFetchRate {
  double fetchesPerSecond = 0.0;
  double milliseconds = 0.0;
  double fetches = 0.0;
};

// Trilinear fetches per second from the volume's texture on `device`, with coherent access (each thread walks
// a short ray, neighbouring threads neighbouring rays), as a ray marcher reads.
TextureFetchRate measureTextureFetchRate(const LoadedVolume& volume, int device, int width, int height, int stepsPerRay);

// Solves one lens path grid `repeats` times on `device` (the volume made resident first) and reports the card's
// time of each solve; `field` receives the last solve's field.
std::vector<CudaPathTiming> timeLensPathGrid(const LoadedVolume& volume, int device, const LensPathGridProblem& problem,
                                             int repeats, LensPathGridField& field);

}  // namespace unveil
