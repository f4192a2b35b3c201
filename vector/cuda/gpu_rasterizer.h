// The CUDA rasterisation path behind a plain C++ interface: device binning with atomics, then the Gaussian by
// separable device passes or by cuFFT, normalisation on the device. Compiled only when the build has CUDA.
#pragma once

#include <string>
#include <vector>

#include "render/volume.h"
#include "vector/rasterizer.h"

namespace unveil::vector::cuda {

// What kAuto means on the device. For R = 3 the separable passes read and write the grid three times (7 taps
// each, from cache), cuFFT runs two transforms over a larger padded grid: separable is expected to be faster.
// Not yet measured on a device: bench/gpu/vector_session.sh times both (see bench/RESULTS.md).
inline constexpr RasterMethod kDeviceDefaultMethod = RasterMethod::kSeparable;

// True when a CUDA device answers; otherwise why says what the runtime reported.
bool deviceAvailable(std::string* why = nullptr);

struct DeviceDensity {
  Volume volume;      // options.type, normalised as options.normalize asks
  double rawMax = 0;  // density maximum before normalisation
};

// method: kSeparable or kFft. Throws RasterError when the device lacks memory for the grid, BackendError for
// failing CUDA calls.
DeviceDensity rasterizeOnDevice(const std::vector<Sample>& samples, Vec3i dims, Vec3f spacingMm,
                                const RasterOptions& options, RasterMethod method);

}  // namespace unveil::vector::cuda
