// The obstruction-free fish-eye lens: per-pixel bent ray paths as a short list of straight segments.
// The math is fixed by docs/lens.md: an attracted part parallel to the lens axis up to the stop point, then a
// fish-eye fan, blended with the original ray by a radial weight so the lens has no seam.
#pragma once

#include "render/core/camera.h"
#include "render/core/vec_math.h"

namespace unveil {

constexpr int kMaxLensWaypoints = 8;
// Legs of the centre line (waypoints + the leg to the stop point), plus the fish-eye segment.
constexpr int kMaxLensLegs = kMaxLensWaypoints + 1;
constexpr int kMaxRaySegments = kMaxLensLegs + 1;

enum LensFalloff : int { kFalloffSmooth = 0, kFalloffQuadratic = 1 };

// Everything the per-pixel code needs about the lens for one frame; built on the host by prepareLens.
struct LensFrame {
  int enabled = 0;
  Vec2f centerPx;
  float radiusPx = 120.f;
  float weightScale = 1.f;  // the animation's weight ramp (0 = no lens)
  int falloff = kFalloffSmooth;
  float innerRadius = 0.8f;
  float attraction = 1.f;
  float halfFovRadians = 1.0471976f;  // alpha / 2 as currently animated
  Vec3f pTarget;
  Vec3f pStop;
  Vec3f fishAxis;   // dTarget after the local rotation: the fish-eye looks along it from pStop
  Vec3f fishRight;  // screen right and up carried into the plane perpendicular to fishAxis
  Vec3f fishUp;
  // Centre line: leg 0 runs from the projection of pNear onto the line (legPoint[0], legDir[0]) to
  // legPoint[1]; leg i > 0 runs from legPoint[i] to legPoint[i + 1]; legPoint[legCount] is pStop.
  int legCount = 1;
  Vec3f legPoint[kMaxLensLegs + 1];
  Vec3f legDir[kMaxLensLegs];
  int useFocusTransferFunction = 0;
  int useFocusShading = 0;
};

// w(r): 1 in the lens centre, 0 at and beyond the border.
UNVEIL_HD float lensFalloffWeight(const LensFrame& lens, float r) {
  if (r >= 1.f) return 0.f;
  if (lens.falloff == kFalloffQuadratic) return 1.f - r * r;
  if (r <= lens.innerRadius) return 1.f;
  return 1.f - smoothstepf(lens.innerRadius, 1.f, r);
}

// Lens-space offset u = (px - center) / R of an image point.
UNVEIL_HD Vec2f lensOffset(const LensFrame& lens, float px, float py) {
  return {(px - lens.centerPx.x) / lens.radiusPx, (py - lens.centerPx.y) / lens.radiusPx};
}

// One straight piece of a ray path: p(s) = origin + s * velocity for s in [sBegin, sEnd).
struct RaySegment {
  Vec3f origin;
  Vec3f velocity;
  float sBegin;
  float sEnd;
};

struct RayPath {
  int count = 0;
  int insideLens = 0;  // the pixel lies inside the lens disk (r < 1): focus transfer function applies
  RaySegment segment[kMaxRaySegments];
};

// The fish-eye direction for lens offset u: fishAxis turned by r * alpha / 2 towards the offset's direction.
UNVEIL_HD Vec3f fishEyeDirection(const LensFrame& lens, Vec2f u) {
  const float r = sqrtf(u.x * u.x + u.y * u.y);
  Vec3f e = r > 0.f ? normalize(lens.fishRight * u.x - lens.fishUp * u.y) : lens.fishRight;
  const float theta = r * lens.halfFovRadians;
  return lens.fishAxis * cosf(theta) + e * sinf(theta);
}

// Builds the path of the ray (pNear, d) for the pixel at lens offset u with blend weight w > 0:
// p(s) = p0(s) + w * (p1(s) - p0(s)), piecewise linear with the breakpoints of p1.
UNVEIL_HD void buildLensPath(const LensFrame& lens, Vec3f pNear, Vec3f d, Vec2f u, float w, RayPath& path) {
  const float a = lens.attraction;
  // Leg 0 starts at the projection of pNear onto the first centre-line leg; the offset from it is kept,
  // scaled by (1 - a), along the whole centre line.
  const Vec3f firstDir = lens.legDir[0];
  const Vec3f legEnd0 = lens.legPoint[1];
  float len0 = dot(legEnd0 - pNear, firstDir);
  if (len0 < 0.f) len0 = 0.f;
  const Vec3f c0 = legEnd0 - firstDir * len0;
  const Vec3f offset = (pNear - c0) * (1.f - a);

  path.count = 0;
  float s = 0.f;
  for (int leg = 0; leg < lens.legCount; ++leg) {
    const Vec3f start = leg == 0 ? c0 : lens.legPoint[leg];
    const Vec3f dir = lens.legDir[leg];
    const float legLength = leg == 0 ? len0 : dot(lens.legPoint[leg + 1] - start, dir);
    // p1(s') = start + offset + (s' - s) * dir on [s, s + legLength)
    const Vec3f p1Origin = start + offset - dir * s;
    RaySegment& seg = path.segment[path.count++];
    seg.origin = pNear + (p1Origin - pNear) * w;
    seg.velocity = d + (dir - d) * w;
    seg.sBegin = s;
    seg.sEnd = s + legLength;
    s += legLength;
  }
  // Fish-eye fan from the end of the centre line (pStop plus the kept offset).
  const Vec3f dFish = fishEyeDirection(lens, u);
  const Vec3f p1Origin = lens.pStop + offset - dFish * s;
  RaySegment& seg = path.segment[path.count++];
  seg.origin = pNear + (p1Origin - pNear) * w;
  seg.velocity = d + (dFish - d) * w;
  seg.sBegin = s;
  seg.sEnd = 3.0e38f;
}

}  // namespace unveil
