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

// Everything the per-pixel code needs about the lens for one frame; built on the host by makeLensFrame
// (render/frame.h).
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
  // Distance along the centre line from the end of leg 0 to the start of leg i (legStartS[1] = 0); index
  // legCount gives the start of the fish-eye segment.
  float legStartS[kMaxLensLegs + 1];
  // Length of leg i > 0 (legStartS[i + 1] - legStartS[i], taken in double so that it keeps its precision when the
  // centre line runs far away).
  float legLengthMm[kMaxLensLegs];
  // Set by prepareFrame when the centre line is so long that positions measured from the ray's start would lose
  // float precision (waypoints or a stop point far outside the volume): each segment is then given from its own
  // start, with its own grid of samples (pathSegment).
  int localSegments = 0;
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

// A ray's path, held compactly so that device code keeps it in registers: segments are derived on demand
// (pathSegment) rather than stored, since a lens path has up to kMaxRaySegments of them.
struct RayPath {
  int count = 0;       // number of segments
  int insideLens = 0;  // the pixel lies inside the lens disk (r < 1): focus transfer function applies
  Vec3f pNear;         // start of the original ray, s = 0
  Vec3f d;             // direction of the original ray
  float w = 0.f;       // blend weight; 0 for a straight ray
  float sStraightEnd = 0.f;  // straight rays: where the ray leaves the box
  Vec2f u;             // lens offset of the pixel
  Vec3f c0;            // projection of pNear onto the first centre-line leg
  float len0 = 0.f;    // length of that first leg for this ray
  Vec3f offset;        // (pNear - c0) * (1 - a): kept along the whole centre line
};

// The fish-eye direction for lens offset u: fishAxis turned by r * alpha / 2 towards the offset's direction.
UNVEIL_HD Vec3f fishEyeDirection(const LensFrame& lens, Vec2f u) {
  const float r = sqrtf(u.x * u.x + u.y * u.y);
  Vec3f e = r > 0.f ? normalize(lens.fishRight * u.x - lens.fishUp * u.y) : lens.fishRight;
  const float theta = r * lens.halfFovRadians;
  return lens.fishAxis * cosf(theta) + e * sinf(theta);
}

UNVEIL_HD void makeStraightPath(Vec3f pNear, Vec3f d, float sEnd, RayPath& path) {
  path.count = 1;
  path.pNear = pNear;
  path.d = d;
  path.w = 0.f;
  path.sStraightEnd = sEnd;
}

// The path of the ray (pNear, d) for the pixel at lens offset u with blend weight w > 0:
// p(s) = p0(s) + w * (p1(s) - p0(s)), piecewise linear with the breakpoints of p1 (legCount legs + the fan).
UNVEIL_HD void makeLensPath(const LensFrame& lens, Vec3f pNear, Vec3f d, Vec2f u, float w, RayPath& path) {
  // The arrays hold kMaxLensLegs legs: a frame that claims more is cut there rather than read past them.
  path.count = (lens.legCount < kMaxLensLegs ? lens.legCount : kMaxLensLegs) + 1;
  path.pNear = pNear;
  path.d = d;
  path.w = w;
  path.u = u;
  // Leg 0 starts at the projection of pNear onto the first centre-line leg; the offset from it is kept,
  // scaled by (1 - a), along the whole centre line.
  float len0 = dot(lens.legPoint[1] - pNear, lens.legDir[0]);
  if (len0 < 0.f) len0 = 0.f;
  path.len0 = len0;
  path.c0 = lens.legPoint[1] - lens.legDir[0] * len0;
  path.offset = (pNear - path.c0) * (1.f - lens.attraction);
}

// The fish-eye segment has no end of its own; the volume's box ends it.
constexpr float kFishEyeSegmentEnd = 3.0e38f;

// Segment i of a path (i < path.count).
UNVEIL_HD RaySegment pathSegment(const LensFrame& lens, const RayPath& path, int i) {
  RaySegment seg;
  if (path.w == 0.f) {
    seg.origin = path.pNear;
    seg.velocity = path.d;
    seg.sBegin = 0.f;
    seg.sEnd = path.sStraightEnd;
    return seg;
  }
  Vec3f start, dir;
  const int legCount = lens.legCount < kMaxLensLegs ? lens.legCount : kMaxLensLegs;
  if (i < legCount) {
    start = i == 0 ? path.c0 : lens.legPoint[i];
    dir = lens.legDir[i];
    seg.sBegin = i == 0 ? 0.f : path.len0 + lens.legStartS[i];
    seg.sEnd = i == 0 ? path.len0 : path.len0 + lens.legStartS[i + 1];
  } else {
    start = lens.pStop;
    dir = fishEyeDirection(lens, path.u);
    seg.sBegin = path.len0 + lens.legStartS[legCount];
    seg.sEnd = kFishEyeSegmentEnd;
  }
  seg.velocity = path.d + (dir - path.d) * path.w;
  if (lens.localSegments) {
    // The segment from its own start, s in [0, its length): at s of 1e7 mm and more, origin - s * velocity would
    // cancel away the position's every digit. The blend is written so that w = 1 gives the centre line's own
    // point exactly, whatever the size of p0 there.
    const Vec3f p0Start = path.pNear + path.d * seg.sBegin;
    seg.origin = p0Start * (1.f - path.w) + (start + path.offset) * path.w;
    seg.sEnd = i == 0 ? path.len0 : i < legCount ? lens.legLengthMm[i] : kFishEyeSegmentEnd;
    seg.sBegin = 0.f;
    return seg;
  }
  // p1(s) = start + offset + (s - sBegin) * dir, blended with p0(s) = pNear + s * d.
  const Vec3f p1Origin = start + path.offset - dir * seg.sBegin;
  seg.origin = path.pNear + (p1Origin - path.pNear) * path.w;
  return seg;
}

}  // namespace unveil
