// Threat image projection: choosing a plausible place for a threat in a bag (inside the suitcase, resting on its
// contents, partly hidden behind items of its own density from the view), without touching the bag itself.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "render/core/vec_math.h"
#include "render/tip/material_calibration.h"
#include "render/tip/threat_model.h"
#include "render/tip/threat_raster.h"
#include "render/volume/volume.h"

namespace unveil {

struct ProjectionOptions {
  // Orientations drawn per projection and starting places per orientation: the candidates scored.
  static constexpr int kDefaultOrientations = 16;
  static constexpr int kDefaultSeedsPerOrientation = 24;
  static constexpr int kMaxCandidates = 4096;
  int orientations = kDefaultOrientations;
  int seedsPerOrientation = kDefaultSeedsPerOrientation;
  // Threads rasterising the orientations (0: one per hardware thread); the result is the same for any count.
  int threads = 0;
  // Unit vector from the bag towards the viewer whose view the threat should hide from: by default the demo bag's
  // and the packed bags' default view (examples/packs/real-items-default.json looks the same way).
  Vec3f towardsViewer = normalize(Vec3f{0.3f, -1.f, 0.55f});
  // The suitcase's inside (mm). Empty: a packed bag's recorded suitcase, else the part of the grid enclosed by
  // its contents along all three axes.
  std::optional<Vec3f> interiorMinMm, interiorMaxMm;
  // A voxel counts as hidden behind its own density when the first item of that density on the way to the viewer
  // stands at least this far in front of it (0: any, touching included). A gap leaves the lens room: its rays
  // converge in front of the occluder's far side only where there is space between occluder and threat.
  float minOccluderGapMm = 0.f;
  // Share of the threat's voxels that must stay clear of anything opaque from the view, so that a part of it shows
  // (the screener's pick lands there); and the largest share of its voxels that may overlap solid items.
  static constexpr float kMinVisibleShare = 0.10f;
  static constexpr float kMaxSolidOverlapShare = 0.01f;
  // Share of the voxels around the threat that must hold something: it rests on or leans against the contents.
  static constexpr float kMinContactShare = 0.02f;
  // At most this many of the threat's voxels are followed towards the viewer to score a candidate.
  static constexpr int kMaxScoreRays = 2048;
  // At most this many voxels test a candidate while it settles (the full set decides at the end).
  static constexpr int kMaxSettleSamples = 1024;
};

// A threat placed in a bag: a small box of threat values and coverage aligned with the bag's grid, where it goes,
// and what the placement measured. The bag is not modified; compositeThreat (tip_composite.h) applies it.
struct Projection {
  // A mark within this distance of the threat's own solid voxels (their centres) counts as a hit.
  static constexpr float kHitMarginMm = 20.f;
  // At most this many solid blocks are kept for scoring (24 bytes each: 384 KiB at most per projection).
  static constexpr std::size_t kMaxSolidBlocks = 16384;

  // The threat's solid voxels (coverage at least 1/2), kept for scoring marks: grouped in cubes of
  // solidBlockVoxels^3 grid voxels, each cube that holds any kept as the box of their centres (bag mm). The edge is
  // 1 (every voxel its own block: distances exact) while the threat has at most kMaxSolidBlocks solid voxels, else
  // the smallest edge that brings the blocks under that; a distance is then short by at most a block's diagonal.
  struct SolidBlock {
    Vec3f minMm, maxMm;
  };

  std::string threatName;
  // The bag it was made for (compositing checks them).
  Vec3i bagDims;
  Vec3f bagSpacingMm;
  VoxelType bagType = VoxelType::kUint16;
  // The box in the bag's voxel indices, inside the grid; per box voxel (x fastest) the threat's value in the bag's
  // scale and its coverage (0..255).
  Vec3i originVoxel;
  Vec3i sizeVoxels;
  std::vector<float> values;
  std::vector<std::uint8_t> coverage;

  ThreatPose pose;
  // World bounding sphere of every voxel the threat touches (mm): what the lens must take in to show all of it.
  Vec3f sphereCenterMm;
  float sphereRadiusMm = 0.f;
  std::vector<SolidBlock> solidBlocks;
  int solidBlockVoxels = 1;
  std::uint64_t solidVoxels = 0;
  // A point on the threat (bag mm): the centre of its solid voxel nearest the centroid of them all, where the lens
  // opens on it (a sphere's centre may lie in air: a shuriken's hole, between a pistol's grip and barrel).
  Vec3f anchorMm;
  // The threat's box, its model's bounds under the pose, as 8 corners (bag mm): corner i lies at the bounds' low
  // or high end along the pose's x, y and z axes as bits 0, 1 and 2 of i say; edges join corners one bit apart.
  std::array<Vec3f, 8> outlineMm{};

  Material primary = Material::kSteel;
  float primaryValue = 0.f;  // in the bag's scale
  std::string calibrationSource;
  Vec3f towardsViewer;
  std::uint32_t seed = 0;
  // Of the threat's voxels (followed towards the viewer through the bag without the threat): the share behind an
  // item of its own density, the share behind anything opaque, and the share of the voxels around it that are
  // occupied.
  float hiddenShare = 0.f;
  float occludedShare = 0.f;
  float contactShare = 0.f;
  int candidatesTried = 0;
  int candidatesValid = 0;

  std::uint64_t voxelCount() const {
    return static_cast<std::uint64_t>(sizeVoxels.x) * static_cast<std::uint64_t>(sizeVoxels.y) *
           static_cast<std::uint64_t>(sizeVoxels.z);
  }
};

// Chooses a place and an orientation for `threat` in `bag`, deterministically for a seed. Throws TipError when no
// candidate is valid (the bag is too full or too small for the threat).
Projection projectThreat(const Volume& bag, const MaterialCalibration& calibration, const ThreatModel& threat,
                         std::uint32_t seed, const ProjectionOptions& options = {});

// The same threat at a given pose (no search): for tests and for replaying a projection.
Projection projectThreatAt(const Volume& bag, const MaterialCalibration& calibration, const ThreatModel& threat,
                           const ThreatPose& pose);

// Distance (mm) from a point to the nearest centre of the threat's solid voxels, through its solid blocks (exact
// while solidBlockVoxels is 1; 0 inside a block's box); infinity for a threat without solid voxels.
float distanceToThreat(const Projection& projection, Vec3f pointMm);

// True when the mark lies within Projection::kHitMarginMm of the threat's solid voxels (distanceToThreat).
bool isHit(const Projection& projection, Vec3f markMm);

// 16 hex digits (FNV-1a, 64 bits) over the box's place, size, values and coverage: two projections with the same
// digest composite the same voxels (a replay checks the threat it projected again against the recorded one).
std::string projectionDigest(const Projection& projection);

// A packed bag's suitcase inside (its recorded outer box less the wall), or nullopt.
bool packedSuitcaseInterior(const Volume& bag, Vec3f& minMm, Vec3f& maxMm);

}  // namespace unveil
