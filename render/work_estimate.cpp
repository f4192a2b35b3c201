// Work bounds of a frame from its geometry alone: per image row, the pixels that can meet the box and the samples
// their paths can take (the argument is in work_estimate.h).
#include "render/work_estimate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace unveil {

namespace {

// In double: the bounds must hold for frames whose coordinates are far beyond float's precision.
struct V3 {
  double x = 0, y = 0, z = 0;
};
V3 v3(Vec3f v) { return {v.x, v.y, v.z}; }
V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V3 operator*(V3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V3 cross(V3 a, V3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
double norm(V3 a) { return std::sqrt(dot(a, a)); }
double angleBetween(V3 a, V3 b) {
  const double n = norm(a) * norm(b);
  if (!(n > 0)) return kPi;
  return std::acos(std::clamp(dot(a, b) / n, -1.0, 1.0));
}

// Slack for the marcher's float rounding: pixels just outside an outline, lengths a little longer, a slot at
// either end of every segment.
constexpr double kPixelMargin = 0.5;
constexpr double kLensPixelMargin = 1e-3;
constexpr double kRelativeMargin = 1e-4;
constexpr double kRoundingSlotsPerSegment = 2.0;

struct Interval {
  int lo = 0, hi = -1;  // pixels lo..hi; empty when hi < lo
  int count() const { return hi >= lo ? hi - lo + 1 : 0; }
};

Interval intersect(Interval a, Interval b) { return {std::max(a.lo, b.lo), std::min(a.hi, b.hi)}; }

// Pixels x of a row of `width` whose centres x + 0.5 lie in [lo, hi].
Interval pixelsBetween(double lo, double hi, int width) {
  const double first = std::max(std::ceil(lo - 0.5), 0.0), last = std::min(std::floor(hi - 0.5), width - 1.0);
  if (!(first <= last)) return {};
  return {static_cast<int>(first), static_cast<int>(last)};
}

class FrameBounds {
 public:
  FrameBounds(const PreparedFrame& frame, const Volume& volume) : p_(frame.params) {
    const CameraFrame& c = p_.camera;
    eye_ = v3(c.eye);
    forward_ = v3(c.forward);
    right_ = v3(c.right);
    up_ = v3(c.up);
    const Vec3f box = volume.extentMm();
    for (int j = 0; j < 8; ++j) {
      corners_[j] = V3{(j & 1) ? box.x : 0.0, (j & 2) ? box.y : 0.0, (j & 4) ? box.z : 0.0};
    }
    const V3 center = v3(box) * 0.5;
    diagonal_ = norm(v3(box));
    const double eyeDistance = norm(eye_ - center);
    lengthMargin_ = kRelativeMargin * (diagonal_ + eyeDistance);
    far_ = !(eyeDistance <= kFarEyeRadii * 0.5 * diagonal_);
    // The box's distance from the eye (0 inside it).
    const V3 outside{std::max({0.0, -eye_.x, eye_.x - box.x}), std::max({0.0, -eye_.y, eye_.y - box.y}),
                     std::max({0.0, -eye_.z, eye_.z - box.z})};
    boxDistance_ = norm(outside);
    eyeInside_ = boxDistance_ <= lengthMargin_;
    step_ = p_.stepMm;
    hardCap_ = maxSamplesPerRay(p_);
    straightCap_ = std::min(hardCap_, (diagonal_ + lengthMargin_) / step_ + kRoundingSlotsPerSegment);
    lens_ = p_.lens.enabled != 0 && p_.lens.weightScale > 0.f;
    if (lens_) lensSlots_ = lensRaySlots();
  }

  // The pixels of the box's outline on screen (its corners' bounding rectangle, or all when a corner is not in
  // front of the eye) with the longest straight chord, plus every pixel whose centre may lie in the lens disk
  // (they lie within its radius grown by half a pixel's diagonal) with a lens ray's bound.
  double quick() const {
    const double pixels = static_cast<double>(p_.camera.width) * p_.camera.height;
    double samples = outlinePixels() * straightCap_;
    if (lens_) {
      const double reach = p_.lens.radiusPx + kLensPixelMargin + 0.7072;
      samples += std::min(pixels, kPi * reach * reach) * lensSlots_;
    }
    return samples;
  }

  double outlinePixels() const {
    const CameraFrame& c = p_.camera;
    const double all = static_cast<double>(c.width) * c.height;
    if (far_ || eyeInside_) return all;
    double xLo = std::numeric_limits<double>::infinity(), xHi = -xLo, yLo = xLo, yHi = -xLo;
    const double pxPerNdcX = 0.5 * c.width / (c.aspect * c.tanHalfFovY), pxPerNdcY = 0.5 * c.height / c.tanHalfFovY;
    for (const V3& corner : corners_) {
      const V3 v = corner - eye_;
      const double depth = dot(v, forward_);
      if (!(depth > kRelativeMargin * norm(v))) return all;
      const double x = 0.5 * c.width + dot(v, right_) / depth * pxPerNdcX;
      const double y = 0.5 * c.height - dot(v, up_) / depth * pxPerNdcY;
      xLo = std::min(xLo, x);
      xHi = std::max(xHi, x);
      yLo = std::min(yLo, y);
      yHi = std::max(yHi, y);
    }
    const Interval columns = pixelsBetween(xLo - kPixelMargin, xHi + kPixelMargin, c.width);
    const Interval rows = pixelsBetween(yLo - kPixelMargin, yHi + kPixelMargin, c.height);
    return static_cast<double>(columns.count()) * rows.count();
  }

  struct Row {
    double samples = 0;
    int rays = 0;
    int lensRays = 0;
  };

  Row row(int y) const {
    const int width = p_.camera.width;
    Interval hits;
    double slots = straightCap_;
    if (far_) {
      hits = {0, width - 1};
    } else {
      hits = straightHits(y, slots);
    }
    Row r;
    Interval lens;
    if (lens_) lens = lensPixels(y);
    const int straight = hits.count() - intersect(hits, lens).count();
    r.rays = straight + lens.count();
    r.lensRays = lens.count();
    r.samples = straight * slots + lens.count() * lensSlots_;
    return r;
  }

 private:
  // The pixels of row y whose straight rays can meet the box, and (in `slots`) the samples any of them can take.
  Interval straightHits(int y, double& slots) const {
    const CameraFrame& c = p_.camera;
    const int width = c.width;
    const double b = (1.0 - 2.0 * (y + 0.5) / c.height) * c.tanHalfFovY;
    const V3 normal = cross(forward_ + up_ * b, right_);  // of the plane holding the row's rays
    const double tolerance = lengthMargin_ * norm(normal);
    double side[8];
    for (int j = 0; j < 8; ++j) side[j] = dot(normal, corners_[j] - eye_);
    V3 points[20];
    int count = 0;
    for (int j = 0; j < 8; ++j) {
      if (std::fabs(side[j]) <= tolerance) points[count++] = corners_[j];
      for (int axis = 1; axis < 8; axis <<= 1) {
        if (j & axis) continue;
        const int k = j | axis;
        if ((side[j] < 0 && side[k] > 0) || (side[j] > 0 && side[k] < 0)) {
          points[count++] = corners_[j] + (corners_[k] - corners_[j]) * (side[j] / (side[j] - side[k]));
        }
      }
    }
    if (count == 0) return {};
    // A corner on the plane is found once for itself and once for each of its edges: keep one of each point
    // (a plane cuts a box in six points at most), so that the distances below stay few.
    int unique = 0;
    for (int i = 0; i < count; ++i) {
      bool seen = false;
      for (int j = 0; j < unique && !seen; ++j) seen = norm(points[i] - points[j]) <= lengthMargin_;
      if (!seen) points[unique++] = points[i];
    }
    count = unique;
    double diameter = 0, farthest = 0;
    for (int i = 0; i < count; ++i) {
      farthest = std::max(farthest, norm(points[i] - eye_));
      for (int j = i + 1; j < count; ++j) diameter = std::max(diameter, norm(points[i] - points[j]));
    }
    const double chord = std::min(diameter, farthest - boxDistance_);
    slots = std::min(straightCap_, (chord + lengthMargin_) / step_ + kRoundingSlotsPerSegment);
    if (eyeInside_) return {0, width - 1};
    // The rays that meet the polygon are those between its outermost points as seen from the eye, when all of it
    // lies in front of the eye; none when all of it lies behind (every camera ray points forward); otherwise any
    // ray of the row may.
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    const double pxPerNdc = 0.5 * width / (c.aspect * c.tanHalfFovY);
    int behind = 0, beside = 0;
    for (int i = 0; i < count; ++i) {
      const V3 v = points[i] - eye_;
      const double depth = dot(v, forward_);
      const double margin = kRelativeMargin * norm(v);
      if (depth < -margin) {
        ++behind;
        continue;
      }
      if (!(depth > margin)) {
        ++beside;
        continue;
      }
      const double px = 0.5 * width + dot(v, right_) / depth * pxPerNdc;
      lo = std::min(lo, px);
      hi = std::max(hi, px);
    }
    if (behind == count) return {};
    if (behind > 0 || beside > 0) return {0, width - 1};
    return pixelsBetween(lo - kPixelMargin, hi + kPixelMargin, width);
  }

  // The pixels of row y inside the lens disk (r < 1), which follow lens paths.
  Interval lensPixels(int y) const {
    const double cx = p_.lens.centerPx.x, cy = p_.lens.centerPx.y, radius = p_.lens.radiusPx;
    const double dy = y + 0.5 - cy;
    const double reach = radius + kLensPixelMargin;
    if (!(std::fabs(dy) < reach)) return {};
    const double half = std::sqrt(reach * reach - dy * dy);
    return pixelsBetween(cx - half, cx + half, p_.camera.width);
  }

  // Samples one lens ray can take: per segment, its s-length or its crossing of the box at its slowest speed.
  double lensRaySlots() const {
    const CameraFrame& c = p_.camera;
    const LensFrame& lens = p_.lens;
    const double ndcX = (2.0 * lens.centerPx.x / c.width - 1.0) * c.aspect * c.tanHalfFovY;
    const double ndcY = (1.0 - 2.0 * lens.centerPx.y / c.height) * c.tanHalfFovY;
    const V3 centre = forward_ + right_ * ndcX + up_ * ndcY;
    // Rays through points within R pixels of the centre are within R / f radians of its ray: the map from the
    // image plane to directions stretches nowhere more than at the principal point, by 1 / f.
    const double focalPx = 0.5 * c.height / c.tanHalfFovY;
    const double spread = lens.radiusPx / focalPx + kRelativeMargin;
    const double weight = std::min(1.0, static_cast<double>(lens.weightScale));
    auto segmentSlots = [&](V3 direction, double extraAngle, double lengthS) {
      double slowest;
      if (norm(direction) > 0) {
        const double theta = std::min(angleBetween(centre, direction) + extraAngle + spread, static_cast<double>(kPi));
        slowest = std::cos(0.5 * theta);
      } else {
        slowest = 1.0 - weight;  // no direction of its own: the blend of the ray's direction alone
      }
      slowest = std::max(slowest * (1.0 - kRelativeMargin), static_cast<double>(kMinSegmentSpeed));
      const double crossing = (diagonal_ + lengthMargin_) / slowest;
      return std::min(lengthS, crossing) / step_ + kRoundingSlotsPerSegment;
    };
    const int legs = std::clamp(lens.legCount, 0, kMaxLensLegs);
    double slots = 0;
    for (int i = 0; i < legs; ++i) {
      double lengthS = std::numeric_limits<double>::infinity();  // leg 0's length depends on the ray
      if (i > 0) {
        const double global = std::fabs(double(lens.legStartS[i + 1]) - lens.legStartS[i]);
        lengthS = std::max(global, std::fabs(double(lens.legLengthMm[i]))) * (1 + kRelativeMargin) + lengthMargin_;
      }
      slots += segmentSlots(v3(lens.legDir[i]), 0.0, lengthS);
    }
    slots += segmentSlots(v3(lens.fishAxis), lens.halfFovRadians, std::numeric_limits<double>::infinity());
    return std::min(slots, hardCap_);
  }

  const RenderParams& p_;
  V3 eye_, forward_, right_, up_;
  V3 corners_[8];
  double diagonal_ = 0, lengthMargin_ = 0, boxDistance_ = 0, step_ = 1;
  double hardCap_ = 0, straightCap_ = 0, lensSlots_ = 0;
  bool far_ = false, eyeInside_ = false, lens_ = false;
};

void requireSameBox(const PreparedFrame& frame, const Volume& volume) {
  const Vec3f a = frame.params.boxMax, b = volume.extentMm();
  if (a.x != b.x || a.y != b.y || a.z != b.z) {
    throw std::invalid_argument("estimateRenderWork: the frame was prepared for a volume of another size");
  }
}

std::uint64_t roundUp(double samples) {
  constexpr double kMax = 1.8e19;  // below 2^64
  return samples >= kMax ? std::numeric_limits<std::uint64_t>::max() : static_cast<std::uint64_t>(std::ceil(samples));
}

}  // namespace

std::uint64_t quickSampleBound(const PreparedFrame& frame, const Volume& volume) {
  requireSameBox(frame, volume);
  return roundUp(FrameBounds(frame, volume).quick());
}

std::vector<std::uint64_t> rowSampleBounds(const PreparedFrame& frame, const Volume& volume, RowBand rows) {
  requireSameBox(frame, volume);
  const RowBand band = rows.within(frame.params.camera.height);
  const FrameBounds bounds(frame, volume);
  std::vector<std::uint64_t> out;
  out.reserve(static_cast<std::size_t>(band.rows()));
  for (int y = band.y0; y < band.y1; ++y) out.push_back(roundUp(bounds.row(y).samples));
  return out;
}

RenderWork estimateRenderWork(const PreparedFrame& frame, const Volume& volume, RowBand rows) {
  requireSameBox(frame, volume);
  const RowBand band = rows.within(frame.params.camera.height);
  const FrameBounds bounds(frame, volume);
  RenderWork work;
  double samples = 0;
  for (int y = band.y0; y < band.y1; ++y) {
    const FrameBounds::Row r = bounds.row(y);
    samples += r.samples;
    work.rays += static_cast<std::uint64_t>(r.rays);
    work.lensRays += static_cast<std::uint64_t>(r.lensRays);
  }
  work.samples = roundUp(samples);
  return work;
}

std::vector<RowBand> splitRowsByWork(const PreparedFrame& frame, const Volume& volume, RowBand rows,
                                     std::uint64_t maxSamplesPerBand, int rowMultiple) {
  const RowBand band = rows.within(frame.params.camera.height);
  if (rowMultiple < 1) throw std::invalid_argument("splitRowsByWork: rowMultiple must be at least 1");
  const std::vector<std::uint64_t> perRow = rowSampleBounds(frame, volume, band);
  std::vector<RowBand> bands;
  int start = band.y0;
  std::uint64_t sum = 0;
  for (int y = band.y0; y < band.y1; y += rowMultiple) {
    const int end = std::min(y + rowMultiple, band.y1);
    std::uint64_t chunk = 0;
    for (int r = y; r < end; ++r) chunk += perRow[static_cast<std::size_t>(r - band.y0)];
    if (y > start && sum + chunk > maxSamplesPerBand) {
      bands.push_back({start, y});
      start = y;
      sum = 0;
    }
    sum += chunk;
  }
  if (band.y1 > start) bands.push_back({start, band.y1});
  return bands;
}

}  // namespace unveil
