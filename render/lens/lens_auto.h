// Automatic lens values: the picked object's region, the standoff whose fish-eye cone is clear, the fov that frames it.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "render/core/vec_math.h"
#include "render/volume/volume.h"

namespace unveil {

struct LensAutoLimits {
  static constexpr int kRegionHalfExtentVoxels = 48;   // region growing stays within this box around the seed
  static constexpr float kRegionOpacity = 0.02f;       // voxels above this opacity can belong to the object
  static constexpr float kRegionValueTolerance = 0.12f;  // ... if their normalised value is this close to the seed's
  static constexpr float kOccluderOpacity = 0.02f;     // cone samples above this opacity block the view
  static constexpr float kAutoFovMargin = 1.15f;       // frame the object with some room around it
  static constexpr float kMaxConeHalfAngleDegrees = 85.f;
  // The cone is sampled on three rings at thirds of its radius and, near its axis where the target is seen, on
  // rings this many voxels apart, this many of them: a small occluder close to the axis of a wide cone would slip
  // between the thirds.
  static constexpr float kConeInnerRingSpacingVoxels = 2.f;
  static constexpr int kConeInnerRings = 8;
  // The stop point keeps this far from matter in front of the target (trilinear samples reach a voxel around).
  static constexpr float kFreeAxisMarginVoxels = 1.f;
};

// The connected voxels of the picked object (same material as the seed), inside a bounded box.
struct TargetRegion {
  Vec3i origin;  // voxel index of the mask's first element
  Vec3i size;
  std::vector<std::uint8_t> inside;  // dilated by one voxel
  bool truncated = false;            // the object reaches the box: its extent is unknown
  bool empty = true;
  Vec3f boundsMinMm, boundsMaxMm;    // of the undilated voxels
  Vec3f centerMm;                    // bounding sphere of the undilated voxels: centroid and farthest corner
  float radiusMm = 0.f;
};

// The regions grown in one volume, kept for the next ask of the same seed voxel, transfer function and bounds: the
// region depends on nothing else, so a kept one is the one growTargetRegion would grow. Sessions and path workers
// that ask again for one target (every camera move of an open lens) grow it once; one of the demo bag's battery at
// 512^3 costs about 16 ms of CPU. Thread-safe; the kEntries most recent are kept. One per volume (the server's
// session::VolumeRecord::targetRegions): a region of one volume must never answer for another.
class TargetRegionCache {
 public:
  static constexpr std::size_t kEntries = 8;

  struct Key {
    Vec3i seed;
    std::vector<Vec4f> lut;
    std::optional<BoxMm> ownWithin;
    bool operator==(const Key& other) const;
  };
  std::shared_ptr<const TargetRegion> find(const Key& key) const;
  void keep(Key key, std::shared_ptr<const TargetRegion> region);
  std::size_t size() const;

 private:
  mutable std::mutex mutex_;
  std::list<std::pair<Key, std::shared_ptr<const TargetRegion>>> entries_;  // most recent first
};

// `ownWithin`, when set, keeps the region inside that box (LensSettings::targetBoundsMm). With `regions` (the
// volume's own cache), a region grown before for the same seed is taken from it, and a new one is kept there.
TargetRegion growTargetRegion(const Volume& volume, const std::vector<Vec4f>& lut, Vec3f targetMm, Vec3f axis,
                              const std::optional<BoxMm>& ownWithin = std::nullopt,
                              TargetRegionCache* regions = nullptr);
bool regionContainsVoxel(const TargetRegion& region, int x, int y, int z);

// How far the stop point may lie in front of the target along -axis and still be in free space: past the target's
// own matter (the samples above kOccluderOpacity that run on from the target), the distance to the first sample
// above it again, less kFreeAxisMarginVoxels; maxMm when none comes within maxMm. Every sample counts, whether the
// grown region holds it or not: an item of the target's material that touches it elsewhere (a flask whose wall a
// bottle leans on) is grown into the region, and the eye must not sit inside it. With `ownWithin`, the target's own
// matter ends at that box: matter that runs on past it is matter in front.
float freeAxisMm(const Volume& volume, const std::vector<Vec4f>& lut, Vec3f targetMm, Vec3f axis, float maxMm,
                 const std::optional<BoxMm>& ownWithin = std::nullopt);

// Largest standoff in [minMm, maxMm] whose cone (apex target - standoff * axis, half-angle halfFov) up to the
// target's front holds no occluder outside the region and whose stop point lies in free space (freeAxisMm);
// fallbackMm, within that free space, when even the smallest cone is blocked; minMm when the free space in front of
// the target is shorter than minMm (the matter in front touches it: no free place exists).
float autoStandoffMm(const Volume& volume, const std::vector<Vec4f>& lut, const TargetRegion& region, Vec3f targetMm,
                     Vec3f axis, float halfFovRadians, float minMm, float maxMm, float fallbackMm,
                     const std::optional<BoxMm>& ownWithin = std::nullopt);

// Field of view (degrees) under which the region's bounding sphere fills the fish-eye from pStop.
float autoFovDegrees(const TargetRegion& region, Vec3f pStop, Vec3f axis, float minDegrees, float fallbackDegrees);

}  // namespace unveil
