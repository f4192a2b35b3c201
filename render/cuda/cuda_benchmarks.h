// Measurements of the card itself, for the benchmarks: the trilinear texture-fetch ceiling, the lens path grid, the
// render kernel's launch shapes.
#pragma once

#include <vector>

#include "render/backend.h"
#include "render/cuda/cuda_launch_shape.h"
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

// What the compiler and the card made of the render kernel of one launch shape.
struct CudaKernelInfo {
  int registers = 0;          // per thread
  int localBytes = 0;         // local memory per thread: registers spilled
  int activeBlocksPerSm = 0;  // blocks of the shape resident per SM, by the occupancy calculator
};

// Renders the frames of `backend` (a CUDA backend, else BackendError) with `shape` from now on, whatever their size;
// the server never calls it, so its frames keep the shape for their size (cudaShapeForFrame). Throws BackendError
// for a shape the kernel is not built for (cudaLaunchShapeProblem), and for any but the default with precomputed
// gradients.
CudaKernelInfo setCudaLaunchShape(RenderBackend& backend, const CudaLaunchShape& shape);
// Gives `backend`'s frames the shape for their size again, as in the server.
void clearCudaLaunchShape(RenderBackend& backend);

// One block of the render kernel as the card ran it: when it started and ended on the card's global timer (ns), on
// which SM, and the tile it rendered (its slice of the frame, its column and row of tiles within the slice).
struct CudaBlockTime {
  unsigned long long startNs = 0, endNs = 0;
  int sm = 0;
  int slice = 0;
  int tileX = 0, tileY = 0;
};

// With `on`, every later frame of `backend` (a CUDA backend, else BackendError) records its blocks' times, which
// lastCudaBlockTimes returns in launch order: a barrier and two timer reads a block, for the benchmarks only.
void recordCudaBlockTimes(RenderBackend& backend, bool on);
std::vector<CudaBlockTime> lastCudaBlockTimes(const RenderBackend& backend);

// Solves one lens path grid `repeats` times on `device` (the volume made resident first) and reports the card's
// time of each solve; `field` receives the last solve's field.
std::vector<CudaPathTiming> timeLensPathGrid(const LoadedVolume& volume, int device, const LensPathGridProblem& problem,
                                             int repeats, LensPathGridField& field);

}  // namespace unveil
