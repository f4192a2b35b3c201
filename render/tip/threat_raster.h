// Rasterising a threat model at a pose into a bag's voxel grid: the threat's values in the bag's own scale (through
// its material calibration) and the share of each voxel it covers.
#pragma once

#include <cstdint>
#include <vector>

#include "render/core/vec_math.h"
#include "render/tip/material_calibration.h"
#include "render/tip/threat_model.h"

namespace unveil {

// Where a threat lies: world = centerMm + axisX * x + axisY * y + axisZ * z for a point (x, y, z) of its frame.
struct ThreatPose {
  Vec3f centerMm;
  Vec3f axisX{1, 0, 0}, axisY{0, 1, 0}, axisZ{0, 0, 1};  // orthonormal, right-handed

  Vec3f toWorld(Vec3f local) const { return centerMm + axisX * local.x + axisY * local.y + axisZ * local.z; }
  Vec3f toLocal(Vec3f world) const {
    const Vec3f d = world - centerMm;
    return {dot(d, axisX), dot(d, axisY), dot(d, axisZ)};
  }
};

// A rotation drawn uniformly from all orientations, from three numbers uniform in [0, 1) (Shoemake's method).
ThreatPose uniformRotation(float u1, float u2, float u3);

struct RasterLimits {
  // Voxels of the threat's box; a threat of 300 mm at 0.3 mm voxels stays below.
  static constexpr std::uint64_t kMaxVoxels = std::uint64_t{1} << 27;
};

struct RasterizedThreat {
  Vec3i originVoxel;  // grid index of the box's first voxel (may lie outside a bag's grid)
  Vec3i sizeVoxels;
  // Per box voxel, x fastest: the threat's value (its materials mixed where several share a voxel) and the share
  // of the voxel it covers, 0 to 1.
  std::vector<float> values;
  std::vector<float> coverage;
  // Bounding sphere of every voxel the threat covers at all (so it bounds the smoothed edge too), world mm.
  Vec3f sphereCenterMm;
  float sphereRadiusMm = 0.f;
  std::uint64_t solidVoxels = 0;  // coverage >= 1/2

  std::uint64_t index(int x, int y, int z) const {
    return (static_cast<std::uint64_t>(z) * static_cast<std::uint64_t>(sizeVoxels.y) + static_cast<std::uint64_t>(y)) *
               static_cast<std::uint64_t>(sizeVoxels.x) +
           static_cast<std::uint64_t>(x);
  }
};

// Voxel centres at (i + 0.5) * spacing, as in every volume. Edges are smoothed over one voxel (the smallest
// spacing), as the bag painter does, so thin blades keep partial coverage instead of vanishing between voxels.
// Throws TipError when the box would exceed RasterLimits::kMaxVoxels.
RasterizedThreat rasterizeThreat(const ThreatModel& model, const ThreatPose& pose, Vec3f spacingMm,
                                 const MaterialCalibration& calibration);

}  // namespace unveil
