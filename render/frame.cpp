// Frame preparation: camera, tables, skip flags, and the lens with its automatic values resolved.
#include "render/frame.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "render/volume/host_sampler.h"
#include "render/lens/lens_auto.h"

namespace unveil {

namespace {

constexpr float kDefaultStandoffFraction = 0.02f;  // of the box diagonal, when no clear cone exists
constexpr float kMaxStandoffFractionOfEyeDistance = 0.9f;
constexpr float kAutoFovSearchMinDegrees = 40.f;
constexpr float kAutoFovSearchStepDegrees = 10.f;

// Rewrites the table's opacity, given per referenceStepMm, as opacity per step of stepMm: 1 - (1 - a)^ratio.
// Rays outside the lens (and every unbent segment) advance by exactly one step of material per sample, so the
// marcher then uses the table as it is, with no power per sample; it corrects only segments of other speeds.
void correctOpacityForStep(std::vector<Vec4f>& lut, float stepRatio) {
  for (Vec4f& e : lut) {
    const double a = std::min(static_cast<double>(e.w), static_cast<double>(kMaxSampleOpacity));
    e.w = a > 0.0 ? static_cast<float>(1.0 - std::pow(1.0 - a, static_cast<double>(stepRatio))) : 0.f;
  }
}

// The table as the marcher sees it. visibleFrom: lookupTransferFunction interpolates entries i and i + 1 at
// x = value * (size - 1) with i = floor(x), so its opacity is 0 while x <= first - 1, first being the first entry
// with opacity; x grows with value, so the largest value whose x stays there bounds the clear values.
TransferFunctionView tableView(const std::vector<Vec4f>& lut) {
  TransferFunctionView view{lut.data(), static_cast<int>(lut.size())};
  const auto visible = std::find_if(lut.begin(), lut.end(), [](const Vec4f& e) { return e.w > 0.f; });
  if (visible == lut.begin() || lut.size() < 2) return view;
  if (visible == lut.end()) {
    view.visibleFrom = INFINITY;
    return view;
  }
  const float limit = static_cast<float>(visible - lut.begin() - 1);
  const float n = static_cast<float>(lut.size() - 1);
  float v = limit / n;
  while (v > 0.f && v * n > limit) v = std::nextafter(v, 0.f);
  view.visibleFrom = v;
  return view;
}

std::string str(Vec2f v) { return "(" + std::to_string(v.x) + ", " + std::to_string(v.y) + ")"; }

// NaN and infinities would pass the range checks below unnoticed (every comparison with NaN is false).
void requireFinite(float v, const char* what) {
  if (!std::isfinite(v)) throw FrameError(std::string(what) + " is not a finite number");
}
void requireFinite(Vec3f v, const char* what) {
  if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z)) {
    throw FrameError(std::string(what) + " is not a finite point");
  }
}
void requireFinite(Vec2f v, const char* what) {
  if (!std::isfinite(v.x) || !std::isfinite(v.y)) throw FrameError(std::string(what) + " is not a finite point");
}

void requireFiniteLens(const LensSettings& s) {
  requireFinite(s.centerPx, "lens.centerPx");
  requireFinite(s.radiusPx, "lens.radiusPx");
  if (s.target) requireFinite(*s.target, "lens.target");
  requireFinite(s.attraction, "lens.attraction");
  if (s.fovDegrees) requireFinite(*s.fovDegrees, "lens.fovDegrees");
  requireFinite(s.yawDegrees, "lens.yawDegrees");
  requireFinite(s.pitchDegrees, "lens.pitchDegrees");
  if (s.standoffMm) requireFinite(*s.standoffMm, "lens.standoffMm");
  requireFinite(s.innerRadius, "lens.innerRadius");
  requireFinite(s.progress, "lens.progress");
  for (const Vec3f& waypoint : s.path) requireFinite(waypoint, "lens.path waypoint");
}

CameraFrame cameraFrameFor(const RenderView& view) {
  const CameraSettings& c = view.camera;
  if (view.width < 1 || view.height < 1) throw FrameError("image size must be positive");
  requireFinite(c.eye, "camera.eye");
  requireFinite(c.center, "camera.center");
  requireFinite(c.up, "camera.up");
  if (length(c.center - c.eye) <= 0.f) throw FrameError("camera: eye and center coincide");
  if (length(cross(normalize(c.center - c.eye), normalize(c.up))) < 1e-4f) {
    throw FrameError("camera: up is parallel to the viewing direction");
  }
  if (!(c.fovYDegrees > 0.f && c.fovYDegrees < 180.f)) throw FrameError("camera: fovYDegrees out of range");
  return makeCameraFrame(c.eye, c.center, c.up, c.fovYDegrees, view.width, view.height);
}

std::atomic<std::uint64_t> resolveCount{0};

// The direction the fish-eye looks along: towards the target (or along the last waypoint leg), turned by the
// local rotation (positive yaw to the right, positive pitch upwards).
Vec3f lensAxis(const LensSettings& lens, Vec3f target, const CameraFrame& camera) {
  const Vec3f from = lens.path.empty() ? camera.eye : lens.path.back();
  Vec3f d = normalize(target - from);
  if (length(d) == 0.f) d = camera.forward;
  const float yaw = -radiansFromDegrees(lens.yawDegrees);
  const float pitch = radiansFromDegrees(lens.pitchDegrees);
  const Vec3f yawed = rotateAbout(d, camera.up, yaw);
  const Vec3f rightYawed = rotateAbout(camera.right, camera.up, yaw);
  return normalize(rotateAbout(yawed, rightYawed, pitch));
}

// The radius clamp and the angle the disk subtends: what the renderer needs beyond the lens's own values.
ResolvedLens completeLens(const LensSettings& lens, const CameraFrame& camera) {
  requireFiniteLens(lens);
  if (lens.path.size() > static_cast<std::size_t>(kMaxLensWaypoints)) {
    throw FrameError("lens.path: at most " + std::to_string(kMaxLensWaypoints) + " waypoints");
  }
  ResolvedLens resolved;
  resolved.settings = lens;
  resolved.radiusPx = clampLensRadiusPx(lens.radiusPx, camera.width, camera.height);
  resolved.settings.radiusPx = resolved.radiusPx;
  resolved.alpha0Degrees = lensDiskAngleDegrees(camera, resolved.radiusPx);
  return resolved;
}

}  // namespace

float clampLensRadiusPx(float radiusPx, int widthPx, int heightPx) {
  const float maxRadius = 0.5f * static_cast<float>(std::min(widthPx, heightPx));
  return std::clamp(radiusPx, LensSettings::kMinRadiusPx, std::max(maxRadius, LensSettings::kMinRadiusPx));
}

bool lensIsExplicit(const LensSettings& lens) {
  return lens.target.has_value() && lens.standoffMm.has_value() && lens.fovDegrees.has_value();
}

std::uint64_t lensResolveCount() { return resolveCount.load(); }

float lensDiskAngleDegrees(const CameraFrame& camera, float radiusPx) {
  return degreesFromRadians(2.f * std::atan(radiusPx / focalLengthPx(camera)));
}

LensFrame makeLensFrame(const ResolvedLens& resolved, const CameraFrame& camera) {
  const LensSettings& s = resolved.settings;
  LensFrame lens;
  lens.enabled = 1;
  lens.centerPx = s.centerPx;
  lens.radiusPx = resolved.radiusPx;
  lens.falloff = s.falloff;
  lens.innerRadius = s.innerRadius;
  lens.attraction = std::clamp(s.attraction, 0.f, 1.f);
  // Slow-in/slow-out: the first half converges the rays, the second opens the field of view from alpha0.
  const float progress = std::clamp(s.progress, 0.f, 1.f);
  lens.weightScale = smoothstepf(0.f, 1.f, 2.f * progress);
  const float fov = std::clamp(s.fovDegrees.value_or(120.f), resolved.alpha0Degrees, 180.f);
  const float alpha = lerpf(resolved.alpha0Degrees, fov, smoothstepf(0.f, 1.f, 2.f * progress - 1.f));
  lens.halfFovRadians = 0.5f * radiansFromDegrees(alpha);

  const Vec3f target = *s.target;
  lens.pTarget = target;
  lens.fishAxis = lensAxis(s, target, camera);
  // With waypoints the stop point stays on the last leg, so that the centre line never runs back towards the
  // eye (a path faded in keeps the standoff chosen for the one before).
  float standoff = s.standoffMm.value_or(0.f);
  if (!s.path.empty()) standoff = std::min(standoff, kMaxStandoffFractionOfEyeDistance * length(target - s.path.back()));
  lens.pStop = target - lens.fishAxis * standoff;
  lens.fishRight = normalize(camera.right - lens.fishAxis * dot(camera.right, lens.fishAxis));
  if (length(lens.fishRight) == 0.f) lens.fishRight = normalize(cross(lens.fishAxis, camera.up));
  lens.fishUp = cross(lens.fishRight, lens.fishAxis);

  const int waypoints = static_cast<int>(std::min<std::size_t>(s.path.size(), kMaxLensWaypoints));
  if (waypoints == 0) {
    lens.legCount = 1;
    lens.legDir[0] = lens.fishAxis;
    lens.legPoint[1] = lens.pStop;
  } else {
    lens.legCount = waypoints + 1;
    lens.legDir[0] = normalize(s.path[0] - camera.eye);
    for (int i = 0; i < waypoints; ++i) lens.legPoint[i + 1] = s.path[static_cast<std::size_t>(i)];
    lens.legPoint[waypoints + 1] = lens.pStop;
    for (int i = 1; i <= waypoints; ++i) lens.legDir[i] = normalize(lens.legPoint[i + 1] - lens.legPoint[i]);
  }
  lens.legStartS[0] = 0.f;
  lens.legStartS[1] = 0.f;
  lens.legLengthMm[0] = 0.f;  // leg 0's length depends on the ray (RayPath::len0)
  for (int i = 1; i < lens.legCount; ++i) {
    lens.legStartS[i + 1] = lens.legStartS[i] + dot(lens.legPoint[i + 1] - lens.legPoint[i], lens.legDir[i]);
    const Vec3f a = lens.legPoint[i], b = lens.legPoint[i + 1], dir = lens.legDir[i];
    lens.legLengthMm[i] = static_cast<float>((double(b.x) - a.x) * dir.x + (double(b.y) - a.y) * dir.y +
                                             (double(b.z) - a.z) * dir.z);
  }
  lens.useFocusTransferFunction = s.focusTransferFunction ? 1 : 0;
  lens.useFocusShading = s.focusShading ? 1 : 0;
  return lens;
}

RowBand RowBand::within(int height) const {
  const RowBand band{y0, y1 == kToLastRow ? height : y1};
  if (!(0 <= band.y0 && band.y0 <= band.y1 && band.y1 <= height)) {
    throw std::invalid_argument("rows [" + std::to_string(y0) + ", " + std::to_string(y1) +
                                ") do not lie in a frame of " + std::to_string(height) + " rows");
  }
  return band;
}

bool lensNeedsLocalSegments(const LensFrame& lens, Vec3f boundsCenter, float boundsRadius) {
  // From the volume to the start of the centre line, then along it (in double: the far values are the point).
  auto distance = [](Vec3f a, Vec3f b) {
    const double dx = double(a.x) - b.x, dy = double(a.y) - b.y, dz = double(a.z) - b.z;
    return std::sqrt(dx * dx + dy * dy + dz * dz);
  };
  double reach = distance(lens.legPoint[1], boundsCenter) + distance(lens.pStop, boundsCenter);
  for (int i = 1; i < lens.legCount && i < kMaxLensLegs; ++i) reach += std::fabs(double(lens.legLengthMm[i]));
  return !(reach <= double(kLocalLensSegmentsRadii) * boundsRadius);
}

PickResult pickAt(const Volume& volume, const PreparedFrame& frame, Vec2f px) {
  const MarchResult m =
      withHostSampler(volume, [&](const auto& sampler) { return pickPoint(frame.params, sampler, px.x, px.y); });
  return PickResult{m.hit != 0, m.hitPoint};
}

namespace {

// resolveLens with the frame's camera and its transfer function already baked (not corrected for the step).
ResolvedLens resolveLensWith(const Volume& volume, const RenderView& view, const CameraFrame& camera,
                             const std::vector<Vec4f>& lut, TargetRegionCache* regions = nullptr) {
  ++resolveCount;
  ResolvedLens resolved = completeLens(*view.lens, camera);
  LensSettings& s = resolved.settings;

  if (!s.target) {
    RenderView plain = view;
    plain.lens.reset();
    plain.emptySpaceSkipping = false;
    const PreparedFrame frame = prepareFrame(volume, nullptr, plain);
    const PickResult pick = pickAt(volume, frame, s.centerPx);
    if (!pick.hit) throw FrameError("lens: nothing visible at centerPx " + str(s.centerPx) + " to focus on");
    s.target = pick.point;
  }
  const Vec3f target = *s.target;
  const Vec3f axis = lensAxis(s, target, camera);
  const Vec3f box = volume.extentMm();
  const float voxelMm = minComponent(volume.spacingMm());
  const float fallbackStandoff = kDefaultStandoffFraction * length(box);

  const bool autoStandoff = !s.standoffMm;
  const bool autoFov = !s.fovDegrees;
  TargetRegion region;
  if (autoStandoff || autoFov) region = growTargetRegion(volume, lut, target, axis, s.targetBoundsMm, regions);
  float fov = std::clamp(s.fovDegrees.value_or(120.f), resolved.alpha0Degrees, 180.f);
  auto standoffFor = [&](float fovDegrees) {
    const SlabHit back = intersectBox(target, -axis, Vec3f{0, 0, 0}, box);
    const float toBoxBorder = std::max(back.tFar, 0.f);
    // The stop point lies on the last leg of the centre line: the one from the eye, or from the last waypoint.
    // A target outside the box (given explicitly) can be far from it along the axis: the cone search never
    // looks farther than the box's diagonal, which bounds its work by the box.
    const Vec3f legStart = s.path.empty() ? camera.eye : s.path.back();
    const float maxMm = std::min({toBoxBorder, kMaxStandoffFractionOfEyeDistance * length(target - legStart),
                                  length(box)});
    return autoStandoffMm(volume, lut, region, target, axis, 0.5f * radiansFromDegrees(fovDegrees), voxelMm, maxMm,
                          std::min(fallbackStandoff, std::max(maxMm, voxelMm)), s.targetBoundsMm);
  };
  float standoff = autoStandoff ? standoffFor(fov) : *s.standoffMm;
  if (autoFov && !autoStandoff) {
    fov = autoFovDegrees(region, target - axis * standoff, axis, resolved.alpha0Degrees, 120.f);
  } else if (autoFov) {
    // Both automatic: a narrower fan allows a farther standoff, which in turn needs a narrower fan to frame the
    // object. Take the narrowest candidate that frames the object from its own standoff.
    // When none does (an object large for the clear space in front of it), keep the default fan.
    for (float candidate = std::max(resolved.alpha0Degrees, kAutoFovSearchMinDegrees); candidate <= 180.f;
         candidate += kAutoFovSearchStepDegrees) {
      const float candidateStandoff = standoffFor(candidate);
      const float needed = autoFovDegrees(region, target - axis * candidateStandoff, axis, resolved.alpha0Degrees, 120.f);
      if (needed <= candidate) {
        fov = candidate;
        standoff = candidateStandoff;
        break;
      }
    }
  }
  s.standoffMm = standoff;
  s.fovDegrees = fov;
  return resolved;
}

}  // namespace

ResolvedLens resolveLens(const Volume& volume, const RenderView& view, TargetRegionCache* regions) {
  if (!view.lens) throw FrameError("the view has no lens");
  return resolveLensWith(volume, view, cameraFrameFor(view), bakeTransferFunction(view.transferFunction), regions);
}

PreparedFrame prepareFrame(const Volume& volume, const BrickRanges* ranges, const RenderView& view) {
  PreparedFrame f;
  RenderParams& p = f.params;
  p.camera = cameraFrameFor(view);
  p.boxMax = volume.extentMm();
  p.spacingMm = volume.spacingMm();
  p.voxelFromWorld = Vec3f{1.f, 1.f, 1.f} / p.spacingMm;
  p.referenceStepMm = minComponent(p.spacingMm);
  if (!(view.stepVoxels >= kMinStepVoxels)) {
    throw FrameError("stepVoxels must be at least " + std::to_string(kMinStepVoxels));
  }
  p.stepMm = view.stepVoxels * p.referenceStepMm;
  p.boundsCenter = p.boxMax * 0.5f;
  p.boundsRadius = 0.5f * length(p.boxMax);
  p.background = view.background;
  p.shading = view.shading;
  p.focusShading = view.shading;

  // The tables' opacity is corrected for the step here; a zero stays zero, so the skip flags are the same.
  const float stepRatio = p.stepMm / p.referenceStepMm;
  p.referenceStepMm = p.stepMm;
  f.lut = bakeTransferFunction(view.transferFunction);
  if (view.lens) {
    f.lens = lensIsExplicit(*view.lens) ? completeLens(*view.lens, p.camera)
                                        : resolveLensWith(volume, view, p.camera, f.lut);
  }
  const bool skipping = ranges != nullptr && view.emptySpaceSkipping;
  if (skipping) f.occupied = skipTable(*ranges, f.lut);
  correctOpacityForStep(f.lut, stepRatio);
  p.transferFunction = tableView(f.lut);
  p.focusTransferFunction = p.transferFunction;
  if (skipping) p.skip = {f.occupied->data(), ranges->bricks, static_cast<float>(ranges->brickVoxels), 1};
  p.focusSkip = p.skip;

  if (f.lens) {
    p.lens = makeLensFrame(*f.lens, p.camera);
    p.lens.localSegments = lensNeedsLocalSegments(p.lens, p.boundsCenter, p.boundsRadius) ? 1 : 0;
    const LensSettings& s = f.lens->settings;
    if (s.focusTransferFunction) {
      f.focusLut = bakeTransferFunction(*s.focusTransferFunction);
      if (skipping) {
        f.focusOccupied = skipTable(*ranges, f.focusLut);
        p.focusSkip = {f.focusOccupied->data(), ranges->bricks, static_cast<float>(ranges->brickVoxels), 1};
      }
      correctOpacityForStep(f.focusLut, stepRatio);
      p.focusTransferFunction = tableView(f.focusLut);
    }
    if (s.focusShading) p.focusShading = *s.focusShading;
  }
  return f;
}

}  // namespace unveil
