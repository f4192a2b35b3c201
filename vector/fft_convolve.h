// FFT convolution of a binned density grid with the truncated Gaussian: padded sizes, the kernel's spectrum, FFTW.
#pragma once

#include <cstdint>
#include <vector>

#include "render/volume/volume.h"
#include "vector/rasterizer.h"

namespace unveil::vector {

// The transform's real grid: each axis padded by the tap radius (so the circular convolution wraps only into
// the padding, never onto voxels that are kept) and rounded up to a product of 2, 3, 5 and 7.
struct FftLayout {
  Vec3i padded{};
  int complexX = 0;  // padded.x / 2 + 1 complex values per row of the half spectrum
  std::uint64_t realRowPitch() const { return 2ull * static_cast<std::uint64_t>(complexX); }
  std::uint64_t realSlicePitch() const { return realRowPitch() * static_cast<std::uint64_t>(padded.y); }
  // The in-place buffer: the half spectrum, equally the real grid with rows padded to realRowPitch.
  std::uint64_t bufferFloats() const { return realSlicePitch() * static_cast<std::uint64_t>(padded.z); }
  std::uint64_t bufferBytes() const { return bufferFloats() * sizeof(float); }
};

// Smallest n >= minimum whose only prime factors are 2, 3, 5 and 7 (FFTW and cuFFT are fastest on those).
int fftFriendlySize(int minimum);
FftLayout fftLayout(Vec3i dims, double radiusVoxels);

// Bytes the FFT path needs besides nothing else: its buffer plus the float grid it hands back.
std::uint64_t fftWorkBytes(Vec3i dims, double radiusVoxels);

// DFT of the symmetric 1-D taps (centre at index 0, negative offsets wrapped) over n points: real, since the taps
// are even. count values: count = n for full axes, n / 2 + 1 for the half-spectrum axis. The 3-D kernel is the
// product of its three axes, so its spectrum is the product of these.
std::vector<float> tapSpectrum(const std::vector<float>& taps, int n, int count);

// Throws RasterError when fftWorkBytes exceeds limits.maxBytes, naming both sizes.
void checkFftMemory(Vec3i dims, double radiusVoxels, const VolumeLimits& limits);

// Bins the samples and convolves by FFTW (single precision, threaded); writes dims voxels to grid (x fastest).
void fftConvolveSamples(const std::vector<Sample>& samples, Vec3i dims, float* grid, const RasterOptions& options);

}  // namespace unveil::vector
