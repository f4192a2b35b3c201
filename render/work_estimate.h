// Upper bounds of a frame's work, known before it is rendered: for refusing a request that would take too long and
// for cutting a frame into bands of bounded work.
#pragma once

#include <cstdint>
#include <vector>

#include "render/frame.h"
#include "render/volume/volume.h"

namespace unveil {

// A frame's (or a band's) work, bounded from above.
struct RenderWork {
  std::uint64_t samples = 0;   // bounds RenderStats::samples of the render, on every backend
  std::uint64_t rays = 0;      // pixels whose ray may meet the volume (straight rays that hit its box, lens rays)
  std::uint64_t lensRays = 0;  // of them, the pixels inside the lens disk
};

// How the bound is made, cheaply (a few dozen operations per image row, none per pixel) and conservatively:
// - A straight ray takes at most one sample per step of its chord through the box, plus one. The rays of an image
//   row lie in one plane through the eye; the plane cuts the box in a convex polygon, which gives the row's
//   pixels that can hit the box (those between the polygon's outermost points on screen) and a bound of their
//   chords (the polygon's diameter, and its farthest point's distance less the box's distance from the eye).
// - A lens ray (a pixel inside the lens disk) takes, per segment of its path, at most one sample per step of s
//   over the segment's length and its crossing of the box, plus two. A segment's speed is bounded from below by
//   the widest angle between the pixel rays of the disk and the segment's direction (for blends of two unit
//   directions at an angle theta apart, |v| >= cos(theta / 2)), and never counts below kMinSegmentSpeed, at which
//   the marcher lengthens its step.
// Skipping empty space and early ray termination only lower the real count, by how much depends on the data and
// the transfer function: the bound is the work of a transfer function that shows everything faintly. A camera
// far from the volume (kFarEyeRadii) counts every pixel with the box's diagonal, since rounding there moves rays.
RenderWork estimateRenderWork(const PreparedFrame& frame, const Volume& volume, RowBand rows = {});

// A looser bound of the samples of the whole frame, in a handful of operations (no pass over the rows): every
// pixel counted as meeting the box with the longest chord, every pixel of the lens disk's square as a lens ray.
// At least estimateRenderWork(frame, volume).samples; for deciding at once that a frame is small.
std::uint64_t quickSampleBound(const PreparedFrame& frame, const Volume& volume);

// The bound per image row of `rows` (element i for row rows.y0 + i); they add up to estimateRenderWork's samples.
std::vector<std::uint64_t> rowSampleBounds(const PreparedFrame& frame, const Volume& volume, RowBand rows = {});

// Cuts `rows` into consecutive bands whose bounds stay within maxSamplesPerBand where one row or a multiple of
// rowMultiple rows allows (a single row above it is a band of its own, or rowMultiple rows when rowMultiple > 1).
// Every band but the last starts and ends on a multiple of rowMultiple counted from rows.y0.
std::vector<RowBand> splitRowsByWork(const PreparedFrame& frame, const Volume& volume, RowBand rows,
                                     std::uint64_t maxSamplesPerBand, int rowMultiple = 1);

// A camera farther than this many bounding radii from the volume's centre gets the coarse bound (see above).
constexpr double kFarEyeRadii = 64.0;

}  // namespace unveil
