// Without CUDA in the build: no device compositing (tip_composite_cuda.cu provides it otherwise).
#include "render/tip/tip_composite_cuda.h"

#if !defined(UNVEIL_HAVE_CUDA)

namespace unveil {

namespace {
[[noreturn]] void noCuda() { throw TipError("this build has no CUDA: composite threats with compositeThreat on the CPU"); }
}  // namespace

bool tipCudaAvailable() { return false; }

void compositeThreatOnDevice(void*, const Projection&, void*, TipCudaTiming*) { noCuda(); }

Volume compositeThreatCuda(const Volume&, const Projection&, TipCudaTiming*) { noCuda(); }

}  // namespace unveil

#endif
