// The per-pixel ray marcher, written once for every backend: ray paths (straight or bent by the lens),
// empty-space skipping per straight segment, transfer function, shading, front-to-back compositing.
#pragma once

#include <cstdint>

#include "render/core/camera.h"
#include "render/core/lens.h"
#include "render/core/transfer_function.h"
#include "render/core/vec_math.h"

namespace unveil {

// Coarse occupancy of the volume under one transfer function: a brick is 0 when no sample whose trilinear or
// gradient footprint touches it can have opacity. Plain view of host or device memory.
struct SkipGridView {
  const std::uint8_t* occupied = nullptr;  // bricks.x * bricks.y * bricks.z flags, x fastest
  Vec3i bricks;
  float brickVoxels = 8.f;
  int enabled = 0;
};

struct RenderParams {
  CameraFrame camera;
  Vec3f boxMax;          // the world box is [0, boxMax] in mm
  Vec3f spacingMm;
  Vec3f voxelFromWorld;  // 1 / spacing
  float stepMm = 0.5f;   // distance in s between samples
  float referenceStepMm = 1.f;  // transfer-function opacity is defined per this length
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

UNVEIL_HD bool brickOccupied(const SkipGridView& g, Vec3f voxel) {
  const int bx = static_cast<int>(voxel.x / g.brickVoxels);
  const int by = static_cast<int>(voxel.y / g.brickVoxels);
  const int bz = static_cast<int>(voxel.z / g.brickVoxels);
  if (bx < 0 || by < 0 || bz < 0 || bx >= g.bricks.x || by >= g.bricks.y || bz >= g.bricks.z) return true;
  return g.occupied[(static_cast<std::int64_t>(bz) * g.bricks.y + by) * g.bricks.x + bx] != 0;
}

// Largest s at which the segment line is still inside the brick holding `voxel`.
UNVEIL_HD float brickExit(const RenderParams& p, const SkipGridView& g, const RaySegment& seg, Vec3f voxel) {
  const float b = g.brickVoxels;
  const Vec3f lo{floorf(voxel.x / b) * b * p.spacingMm.x, floorf(voxel.y / b) * b * p.spacingMm.y,
                 floorf(voxel.z / b) * b * p.spacingMm.z};
  const Vec3f hi = lo + Vec3f{b * p.spacingMm.x, b * p.spacingMm.y, b * p.spacingMm.z};
  return intersectBox(seg.origin, seg.velocity, lo, hi).tFar;
}

// Marches every segment of `path` on one global grid of s (samples at (k + 0.5) * step), so that splitting
// a straight ray into segments never moves a sample.
template <MarchMode kMode, class Sampler>
UNVEIL_HD MarchResult marchPath(const RenderParams& p, const Sampler& sampler, const RayPath& path) {
  MarchResult result;
  const TransferFunctionView& tf = path.insideLens && p.lens.useFocusTransferFunction ? p.focusTransferFunction
                                                                                        : p.transferFunction;
  const SkipGridView& skip = path.insideLens && p.lens.useFocusTransferFunction ? p.focusSkip : p.skip;
  const ShadingParams& shading = path.insideLens && p.lens.useFocusShading ? p.focusShading : p.shading;
  const float threshold = kMode == MarchMode::kPick ? p.pickThreshold : p.opacityThreshold;
  const float step = p.stepMm;
  const float kMaxOpacity = 0.999999f;

  for (int i = 0; i < path.count; ++i) {
    const RaySegment seg = pathSegment(p.lens, path, i);
    const SlabHit box = intersectBox(seg.origin, seg.velocity, Vec3f{0.f, 0.f, 0.f}, p.boxMax);
    const float sLo = maxf(seg.sBegin, box.tNear);
    const float sHi = minf(seg.sEnd, box.tFar);
    if (!(sLo < sHi)) continue;
    const float speed = length(seg.velocity);
    if (!(speed > 1e-6f)) continue;
    // Opacity correction: each step covers speed * step of material, not step.
    const float lengthRatio = speed * step / p.referenceStepMm;
    const Vec3f viewDir = seg.velocity * (-1.f / speed);
    float k = ceilf(sLo / step - 0.5f);
    for (float s = (k + 0.5f) * step; s < sHi; s = (k + 0.5f) * step) {
      const Vec3f pos = seg.origin + seg.velocity * s;
      const Vec3f voxel = pos * p.voxelFromWorld;
      if (skip.enabled && !brickOccupied(skip, voxel)) {
        const float sExit = brickExit(p, skip, seg, voxel);
        const float kNext = ceilf(sExit / step - 0.5f);
        k = kNext > k ? kNext : k + 1.f;
        continue;
      }
      ++result.samples;
      const float value = sampler.sample(voxel);
      const Vec4f rgba = lookupTransferFunction(tf, value);
      if (rgba.w > 0.f) {
        const float alpha = 1.f - exp2f(log2f(1.f - minf(rgba.w, kMaxOpacity)) * lengthRatio);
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
          result.hitPoint = pos;
          return result;
        }
      }
      k += 1.f;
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
