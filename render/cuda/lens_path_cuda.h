// The lens path grid solved on a CUDA device, for a volume resident there as a texture: cell classes, clearance
// and the cost field, equal to solveLensPathGridCpu's on every cell a cheapest path may use. Plain C++: the CUDA
// types stay in lens_path_cuda.cu.
#pragma once

#include <cstdint>
#include <memory>

#include "render/lens/lens_path_grid.h"
#include "render/volume/volume.h"

namespace unveil {

// A resident volume as the solver reads it: a texture object of its raw voxels (point filtering, element reads).
struct CudaPathVolume {
  std::uint64_t pointTexture = 0;  // cudaTextureObject_t
  VoxelType type = VoxelType::kUint8;
  Vec3i dims;
};

struct CudaPathTiming {
  double deviceMs = 0.0;  // classification to the copies back, by the stream's events
  int rounds = 0;         // rounds of relaxation until no tile changed
};

// Device buffers that grow on demand and are reused from one solve to the next. One solve at a time.
class CudaLensPathSolver {
 public:
  // `stream` is a cudaStream_t (null: the default stream) on `device`.
  CudaLensPathSolver(int device, void* stream);
  ~CudaLensPathSolver();
  CudaLensPathSolver(const CudaLensPathSolver&) = delete;
  CudaLensPathSolver& operator=(const CudaLensPathSolver&) = delete;

  // Throws BackendError (render/backend.h) when a CUDA call fails or the relaxation does not settle.
  LensPathGridField solve(const CudaPathVolume& volume, const LensPathGridProblem& problem);
  CudaPathTiming lastTiming() const { return timing_; }

 private:
  struct Buffers;
  int device_;
  void* stream_;
  std::unique_ptr<Buffers> buffers_;
  CudaPathTiming timing_;
};

}  // namespace unveil
