// Compositing a projected threat into a copy of its bag on the CPU (multi-threaded); the CUDA version, bit for bit
// the same, is in tip_composite_cuda.h.
#pragma once

#include <cstdint>
#include <vector>

#include "render/tip/projection.h"
#include "render/volume/volume.h"

namespace unveil {

// Throws TipError when the projection was made for a bag of other dims, spacing or voxel type, or is malformed
// (its arrays do not match its box, its box leaves the grid).
void checkProjectionFits(const Volume& bag, const Projection& projection);

// The threat's values in the bag's voxel type, as compositing uses them: rounded to the nearest integer and
// clamped for uint8 and uint16 (returned as their integer values), unchanged for float32.
std::vector<std::uint32_t> projectionIntegerValues(const Projection& projection);

// A copy of `bag` with the threat composited (compositeVoxel rules, composite_voxel.h); the bag is untouched.
// threadCount 0: one per hardware thread.
Volume compositeThreat(const Volume& bag, const Projection& projection, int threadCount = 0);

// Composites into `volume` in place (a copy the caller already made, or a volume rebuilt for each session).
void compositeThreatInPlace(Volume& volume, const Projection& projection, int threadCount = 0);

}  // namespace unveil
