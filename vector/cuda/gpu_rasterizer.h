// The CUDA rasterisation path behind a plain C++ interface: device binning with atomics, then the Gaussian by
// separable device passes or by cuFFT, normalisation on the device. Compiled only when the build has CUDA.
#pragma once

#include <string>
#include <vector>

#include "render/volume/volume.h"
#include "vector/rasterizer.h"

namespace unveil::vector::cuda {

// What kAuto means on the device. Measured on an H100 (bench/RESULTS.md), the separable passes and cuFFT cost the
// same within a few per cent up to 10^7 points, 512^3 and R = 12 (the card's part is ~10 ms of ~1 s; resampling
// and the upload dominate): separable, which needs no padded grid or plan.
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
