// Compositing a projected threat on the GPU (tip_composite_cuda.cu), bit for bit what the CPU's compositeThreat
// gives. Plain C++: callers need no CUDA headers; without CUDA in the build every call throws TipError.
#pragma once

#include "render/tip/projection.h"
#include "render/volume/volume.h"

namespace unveil {

// True when this build has CUDA and a device is present.
bool tipCudaAvailable();

struct TipCudaTiming {
  double uploadMs = 0.0;     // the bag to the device
  double copyMs = 0.0;       // the device copy that keeps the resident bag untouched
  double compositeMs = 0.0;  // the threat's box, on the device
  double downloadMs = 0.0;   // the result back to the host
};

// Composites in place into a bag already on the device: `deviceVoxels` holds its voxels linearly (x fastest), of
// the projection's bag type and dims, for instance the buffer a session fills its 3-D texture from. `stream` is a
// cudaStream_t (nullptr: the default stream); the call returns when the composite is done. Throws TipError when the
// projection is malformed and BackendError when a CUDA call fails.
void compositeThreatOnDevice(void* deviceVoxels, const Projection& projection, void* stream = nullptr,
                             TipCudaTiming* timing = nullptr);

// Copies `bag` to the device, composites there into a device copy, and returns that copy on the host: the GPU
// counterpart of compositeThreat (for tests, and where the host wants the composite). `timing` receives the phases.
Volume compositeThreatCuda(const Volume& bag, const Projection& projection, TipCudaTiming* timing = nullptr);

}  // namespace unveil
