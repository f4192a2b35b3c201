// Precomputed unit normals per voxel (signed 8-bit), for shading with one interpolated read instead of six.
#pragma once

#include <cstdint>
#include <vector>

#include "render/volume/volume.h"

namespace unveil {

// Components scaled by kNormalScale; w is padding, so that a normal is one 32-bit word (a CUDA char4).
struct PackedNormal {
  std::int8_t x = 0, y = 0, z = 0, w = 0;
};
constexpr float kNormalScale = 127.f;

// The normalised central-difference gradient at every voxel (one voxel each way, clamped at the faces, divided
// by the spacing), as a unit vector; zero where the gradient vanishes. Indexed like the voxels. Split among
// `threads` threads (0: one per hardware thread); the normals do not depend on how many.
std::vector<PackedNormal> computeUnitNormals(const Volume& volume, int threads = 0);

}  // namespace unveil
