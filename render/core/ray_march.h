// The per-pixel ray marcher, written once for every backend: ray paths (straight or bent by the lens),
// empty-space skipping per straight segment, transfer function, shading, front-to-back compositing.
#pragma once

#include <cstdint>

#include "render/core/camera.h"
#include "render/core/lens.h"
#include "render/core/transfer_function.h"
#include "render/core/vec_math.h"

namespace unveil {

// Coarse occupancy of the volume under one transfer function: a brick is empty when no sample whose trilinear or
// gradient footprint touches it can have opacity. Plain view of host or device memory: bricks.x * bricks.y *
// bricks.z flags (x fastest, nonzero = occupied), then as many empty radii: 0 for an occupied brick, else r when
// every brick within Chebyshev distance r - 1 is empty, so that a ray leaves that block of bricks in one jump.
struct SkipGridView {
  const std::uint8_t* occupied = nullptr;
  Vec3i bricks;
  float brickVoxels = 8.f;
  int enabled = 0;
  // Finer, where the sampler reads it (the CPU): clearCellDistances per voxel for this transfer function. When
  // set, it replaces the bricks.
  const std::uint8_t* cellDistance = nullptr;
};

struct RenderParams {
  CameraFrame camera;
  Vec3f boxMax;          // the world box is [0, boxMax] in mm
  Vec3f spacingMm;
  Vec3f voxelFromWorld;  // 1 / spacing
  float stepMm = 0.5f;   // distance in s between samples
  float referenceStepMm = 1.f;  // transfer-function opacity is defined per this length (prepareFrame: stepMm)
  float opacityThreshold = 0.99f;  // early ray termination
  float pickThreshold = 0.5f;
  Vec3f boundsCenter;    // bounding sphere of the box, for lens rays that miss it
  float boundsRadius = 1.f;
  TransferFunctionView transferFunction;
  TransferFunctionView focusTransferFunction;
  ShadingParams shading;
  ShadingParams focusShading;
  SkipGridView skip;
  SkipGridView focusSkip;
  Vec3f background;
  LensFrame lens;
};

// The path of the ray through image point (px, py). Returns false when it cannot meet the volume.
UNVEIL_HD bool computeRayPath(const RenderParams& p, float px, float py, RayPath& path) {
  const Vec3f d = rayDirection(p.camera, px, py);
  const SlabHit hit = intersectBox(p.camera.eye, d, Vec3f{0.f, 0.f, 0.f}, p.boxMax);
  const bool hitsBox = hit.tNear <= hit.tFar && hit.tFar > 0.f;
  const float tEnter = hit.tNear > 0.f ? hit.tNear : 0.f;
  path.insideLens = 0;
  if (p.lens.enabled) {
    const Vec2f u = lensOffset(p.lens, px, py);
    const float r = sqrtf(u.x * u.x + u.y * u.y);
    const float w = lensFalloffWeight(p.lens, r) * p.lens.weightScale;
    if (r < 1.f && p.lens.weightScale > 0.f) path.insideLens = 1;
    if (w > 0.f) {
      Vec3f pNear;
      if (hitsBox) {
        pNear = p.camera.eye + d * tEnter;
      } else {
        // Rays that miss the box may still reach it once bent: start them on the near plane of the bounds.
        const float planeDist = dot(p.boundsCenter - p.camera.eye, p.camera.forward) - p.boundsRadius;
        const float t = planeDist > 0.f ? planeDist / dot(d, p.camera.forward) : 0.f;
        pNear = p.camera.eye + d * t;
      }
      makeLensPath(p.lens, pNear, d, u, w, path);
      return true;
    }
  }
  if (!hitsBox) {
    path.count = 0;
    return false;
  }
  makeStraightPath(p.camera.eye + d * tEnter, d, hit.tFar - tEnter, path);
  return true;
}

// Opacity of one sample is capped below 1 so that the opacity correction's logarithm stays finite.
constexpr float kMaxSampleOpacity = 0.999999f;
// Segments whose material per step is within this ratio of the table's step use the table's opacity as it is.
constexpr float kStepRatioTolerance = 1e-5f;

// Why every march ends. Samples sit in slots k of a grid, s = (k + 0.5) * step, and k is a float holding an
// integer: every iteration of marchPath's loops raises k by at least one, and below 2^24 that always changes k.
// A segment's slots are kept below 2^23 (the two limits below), so each segment ends after at most
// kMaxSegmentSlots + 2 iterations, whatever its coordinates (NaN ends it at once: comparisons with NaN are false).
// Within the box the bound is far lower, maxSamplesPerRay: a straight line crosses the box in at most its
// diagonal, and a segment's samples are never closer in the world than kMinSegmentSpeed steps.
//
// A segment moving slower than this (mm of world per unit of s; straight rays move at 1) is marched with a longer
// step in s, so that its samples are at least kMinSegmentSpeed steps apart in the world: still closer than a
// straight ray's, with the opacity corrected for the length they cover. Without it, a bent ray that nearly turns
// back (its blend of two almost opposite directions) would take 1 / speed times the samples of a straight one.
// Lens segments this slow need a path that reverses by more than about 150 degrees.
constexpr float kMinSegmentSpeed = 0.25f;
// The most slots one segment is marched over (2^22): more than any segment inside the box needs, for every volume
// of equal spacings within VolumeLimits at steps of at least kMinStepVoxels (render/frame.h).
constexpr float kMaxSegmentSlots = 4194304.f;
// A segment that meets the box farther than this many slots along its own parameter (2^20) is re-based at the
// box: its origin moved there and its grid started afresh, so that k and the positions stay small. Only paths that
// come from far outside the volume meet it (a stop point kilometres away); nearer ones keep their grid.
constexpr float kMaxSegmentStartSlot = 1048576.f;
// Segments slower than this are not marched: they do not move. Every path is a blend of unit directions with
// weights in [0, 1], so none is faster than 1; kMaxMarchedSpeed leaves room for rounding and stops infinities.
constexpr float kMinMarchedSpeed = 1e-6f;
constexpr float kMaxMarchedSpeed = 2.f;
// Segments whose origin lies farther out than this (sum of the absolute coordinates, mm), or is not a number, are
// not marched either: positions there have no precision left, and the check keeps NaN and infinities out of the
// sampler's integer conversions. Frames built by prepareFrame stay far below it (coordinates up to 1e9 mm, at
// most eight waypoints).
constexpr float kMaxMarchedOriginMm = 1e15f;

// The most samples (and loop iterations) any ray of a frame with these parameters takes: every segment crosses the
// box once, in at most its diagonal, at world steps of at least kMinSegmentSpeed * stepMm, plus a slot of
// rounding at either end. estimateRenderWork (render/work_estimate.h) gives a much tighter bound per frame.
UNVEIL_HD float maxSamplesPerRay(const RenderParams& p) {
  const int segments = p.lens.enabled ? kMaxRaySegments : 1;
  const float perSegment = length(p.boxMax) / (p.stepMm * kMinSegmentSpeed) + 2.f;
  return static_cast<float>(segments) * minf(perSegment, kMaxSegmentSlots + 2.f);
}

struct MarchResult {
  Vec3f color;        // premultiplied
  float alpha = 0.f;  // accumulated opacity
  int hit = 0;        // pick: the pick threshold was reached
  Vec3f hitPoint;     // pick: world position where it was reached
  std::uint32_t samples = 0;    // volume samples taken along the path
  std::uint32_t gradients = 0;  // gradient evaluations (six fetches each with central differences)
};

enum class MarchMode { kRender, kPick };

// Central differences, one voxel each way; a sampler may supply its own gradient() (e.g. a precomputed volume).
template <class Sampler>
UNVEIL_HD Vec3f centralDifferenceGradient(const Sampler& sampler, Vec3f v, Vec3f spacingMm) {
  const float gx = sampler.sample(Vec3f{v.x + 1.f, v.y, v.z}) - sampler.sample(Vec3f{v.x - 1.f, v.y, v.z});
  const float gy = sampler.sample(Vec3f{v.x, v.y + 1.f, v.z}) - sampler.sample(Vec3f{v.x, v.y - 1.f, v.z});
  const float gz = sampler.sample(Vec3f{v.x, v.y, v.z + 1.f}) - sampler.sample(Vec3f{v.x, v.y, v.z - 1.f});
  return Vec3f{gx / spacingMm.x, gy / spacingMm.y, gz / spacingMm.z};
}

// A segment's line in voxel coordinates, for walking it brick by brick.
struct BrickLine {
  Vec3f origin;
  Vec3f inverseVelocity;  // nudgedReciprocal of the velocity: its signs are the directions of travel
  float brickVoxels = 8.f;
};

// The brick's empty radius: 0 when it may hold visible samples (bricks outside the grid count as such, the
// sampler clamps there).
UNVEIL_HD int brickEmptyRadius(const SkipGridView& g, int bx, int by, int bz) {
  if (bx < 0 || by < 0 || bz < 0 || bx >= g.bricks.x || by >= g.bricks.y || bz >= g.bricks.z) return 0;
  const std::int64_t count = static_cast<std::int64_t>(g.bricks.x) * g.bricks.y * g.bricks.z;
  return g.occupied[count + (static_cast<std::int64_t>(bz) * g.bricks.y + by) * g.bricks.x + bx];
}

// Where the line leaves the block of bricks within Chebyshev distance r - 1 of brick (bx, by, bz), r >= 1.
UNVEIL_HD float blockExit(const BrickLine& line, int bx, int by, int bz, int r) {
  const int ahead = r, behind = 1 - r;  // the block's faces in either direction, from the brick's lower corner
  const Vec3f inv = line.inverseVelocity;
  const float fx = static_cast<float>(bx + (inv.x > 0.f ? ahead : behind)) * line.brickVoxels;
  const float fy = static_cast<float>(by + (inv.y > 0.f ? ahead : behind)) * line.brickVoxels;
  const float fz = static_cast<float>(bz + (inv.z > 0.f ? ahead : behind)) * line.brickVoxels;
  return minf((fx - line.origin.x) * inv.x, minf((fy - line.origin.y) * inv.y, (fz - line.origin.z) * inv.z));
}

// Marches every segment of `path` on one global grid of s (samples at (k + 0.5) * step), so that splitting
// a straight ray into segments never moves a sample; only segments slower than kMinSegmentSpeed, re-based ones
// and those of a frame with localSegments have grids of their own. With skipping, the brick of a sample is looked
// up once per run of samples: the empty block around an empty brick is left in one jump, and the samples of an
// occupied brick are taken up to its exit without further lookups. Which brick a sample right on a brick face counts to
// may differ from a lookup of its own; that changes nothing, since an empty brick's value range covers two voxels
// beyond its faces.
template <MarchMode kMode, class Sampler>
UNVEIL_HD MarchResult marchPath(const RenderParams& p, const Sampler& sampler, const RayPath& path) {
  MarchResult result;
  const TransferFunctionView& tf = path.insideLens && p.lens.useFocusTransferFunction ? p.focusTransferFunction
                                                                                        : p.transferFunction;
  const SkipGridView& skip = path.insideLens && p.lens.useFocusTransferFunction ? p.focusSkip : p.skip;
  const ShadingParams& shading = path.insideLens && p.lens.useFocusShading ? p.focusShading : p.shading;
  const float threshold = kMode == MarchMode::kPick ? p.pickThreshold : p.opacityThreshold;
  const float frameStep = p.stepMm;
  const std::uint8_t* cellDistance = skip.enabled ? skip.cellDistance : nullptr;
  const bool walkBricks = skip.enabled && cellDistance == nullptr;

  for (int i = 0; i < path.count; ++i) {
    RaySegment seg = pathSegment(p.lens, path, i);
    const float speed = length(seg.velocity);
    const float originSize = fabsf(seg.origin.x) + fabsf(seg.origin.y) + fabsf(seg.origin.z);  // NaN stays NaN
    if (!(speed > kMinMarchedSpeed && speed <= kMaxMarchedSpeed && originSize < kMaxMarchedOriginMm)) continue;
    SlabHit box = intersectBox(seg.origin, seg.velocity, Vec3f{0.f, 0.f, 0.f}, p.boxMax);
    float sLo = maxf(seg.sBegin, box.tNear);
    float sHi = minf(seg.sEnd, box.tFar);
    if (!(sLo < sHi)) continue;
    // The step in s: the frame's, or longer for a slow segment (kMinSegmentSpeed). Exactly the frame's otherwise.
    const float step = speed < kMinSegmentSpeed ? frameStep * (kMinSegmentSpeed / speed) : frameStep;
    if (sLo > kMaxSegmentStartSlot * step) {
      // Far along the segment's parameter: move its origin to where it meets the box and march from there.
      seg.origin = seg.origin + seg.velocity * sLo;
      const float shift = sLo;
      box = intersectBox(seg.origin, seg.velocity, Vec3f{0.f, 0.f, 0.f}, p.boxMax);
      sLo = maxf(seg.sBegin - shift, box.tNear);
      sHi = minf(seg.sEnd - shift, box.tFar);
      // Rounding of the far origin can leave the entry far still: such a segment is not marched.
      if (!(sLo < sHi) || sLo > kMaxSegmentStartSlot * step) continue;
    }
    sHi = minf(sHi, sLo + kMaxSegmentSlots * step);
    // Opacity correction: each step covers speed * step of material, not referenceStepMm. Straight segments
    // (speed 1) with a table already corrected for the step need none.
    const float lengthRatio = speed * step / p.referenceStepMm;
    const bool correctOpacity = fabsf(lengthRatio - 1.f) > kStepRatioTolerance;
    const Vec3f viewDir = seg.velocity * (-1.f / speed);
    // Samples in voxel coordinates: one multiply-add per axis and sample.
    const Vec3f voxelOrigin = seg.origin * p.voxelFromWorld;
    const Vec3f voxelVelocity = seg.velocity * p.voxelFromWorld;
    const BrickLine line = walkBricks ? BrickLine{voxelOrigin, nudgedReciprocal(voxelVelocity), skip.brickVoxels}
                                      : BrickLine{};
    // Slightly fewer than exact, so that rounding never carries a jump past the clear cells. Capped so that a jump
    // (at most 254 of them, clear distances being bytes) stays within kMaxSegmentSlots and its conversion to int
    // defined, whatever the line's speed; only lines slower than any the marcher takes meet the cap.
    constexpr float kJumpSafety = 0.999f;
    constexpr float kMaxSlotsPerVoxel = kMaxSegmentSlots / 255.f;
    const float slotsPerVoxel =
        minf(kJumpSafety / (step * maxf(fabsf(voxelVelocity.x), maxf(fabsf(voxelVelocity.y), fabsf(voxelVelocity.z)))),
             kMaxSlotsPerVoxel);
    const float toBrick = 1.f / skip.brickVoxels;
    float k = ceilf(sLo / step - 0.5f);
    for (float s = (k + 0.5f) * step; s < sHi; s = (k + 0.5f) * step) {
      float sRunEnd = sHi;  // the samples of this run, from s up to here, need no lookup
      if (walkBricks) {
        const Vec3f voxel = voxelOrigin + voxelVelocity * s;
        const int bx = floorToInt(voxel.x * toBrick), by = floorToInt(voxel.y * toBrick),
                  bz = floorToInt(voxel.z * toBrick);
        const int radius = brickEmptyRadius(skip, bx, by, bz);
        if (radius > 0) {
          const float kNext = ceilf(blockExit(line, bx, by, bz, radius) / step - 0.5f);
          k = kNext > k ? kNext : k + 1.f;
          continue;
        }
        // Runs of samples between lookups suit the CPU; on the GPU the threads of a warp then wait for each
        // other's runs, and one lookup per sample keeps them in step.
        sRunEnd = Sampler::kLooksUpEverySample ? s : minf(blockExit(line, bx, by, bz, 1), sHi);
      }
      do {
        const Vec3f voxel = voxelOrigin + voxelVelocity * s;
        float value;
        // A sampler that knows the sample to be clear skips the fetch (clear values add nothing), and at a
        // distance d from anything visible the samples up to d - 1 voxels on, in the axis the line moves fastest.
        const int clearDistance = sampler.sampleOrClearDistance(voxel, cellDistance, value);
        if (clearDistance > 0) {
          const int ahead = static_cast<int>(static_cast<float>(clearDistance - 1) * slotsPerVoxel);  // >= 0
          k += ahead > 1 ? static_cast<float>(ahead) : 1.f;
          s = (k + 0.5f) * step;
          continue;
        }
        ++result.samples;
        // Most samples that skipping cannot avoid are clear space next to an object: no table lookup for them.
        const Vec4f rgba = value < tf.visibleFrom ? Vec4f{} : lookupTransferFunction(tf, value);
        if (rgba.w > 0.f) {
          const float alpha =
              correctOpacity ? 1.f - exp2f(log2f(1.f - minf(rgba.w, kMaxSampleOpacity)) * lengthRatio) : rgba.w;
          const float weight = (1.f - result.alpha) * alpha;
          if (kMode == MarchMode::kRender) {
            Vec3f rgb{rgba.x, rgba.y, rgba.z};
            if (shading.enabled) {
              ++result.gradients;
              rgb = shadeSample(shading, rgb, sampler.gradient(voxel, p.spacingMm), viewDir);
            }
            result.color += rgb * weight;
          }
          result.alpha += weight;
          if (result.alpha >= threshold) {
            result.hit = 1;
            result.hitPoint = voxel * p.spacingMm;
            return result;
          }
        }
        k += 1.f;
        s = (k + 0.5f) * step;
      } while (s < sRunEnd);
    }
  }
  return result;
}

// Final colour of pixel (x, y): composited samples over the background.
// `samples` and `gradients` (may be null) receive the work done, for the benchmarks.
template <class Sampler>
UNVEIL_HD Vec4f renderPixel(const RenderParams& p, const Sampler& sampler, int x, int y, std::uint32_t* samples,
                            std::uint32_t* gradients = nullptr) {
  RayPath path;
  MarchResult m;
  if (computeRayPath(p, static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, path)) {
    m = marchPath<MarchMode::kRender>(p, sampler, path);
  }
  if (samples) *samples = m.samples;
  if (gradients) *gradients = m.gradients;
  const float t = 1.f - m.alpha;
  return Vec4f{m.color.x + p.background.x * t, m.color.y + p.background.y * t, m.color.z + p.background.z * t, 1.f};
}

// What a double-click at image point (px, py) selects, through the lens as displayed.
template <class Sampler>
UNVEIL_HD MarchResult pickPoint(const RenderParams& p, const Sampler& sampler, float px, float py) {
  RayPath path;
  if (!computeRayPath(p, px, py, path)) return MarchResult{};
  return marchPath<MarchMode::kPick>(p, sampler, path);
}

}  // namespace unveil
