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

CameraFrame cameraFrameFor(const RenderView& view) {
  const CameraSettings& c = view.camera;
  if (view.width < 1 || view.height < 1) throw FrameError("image size must be positive");
  if (length(c.center - c.eye) <= 0.f) throw FrameError("camera: eye and center coincide");
  if (length(cross(normalize(c.center - c.eye), normalize(c.up))) < 1e-4f) {
    throw FrameError("camera: up is parallel to the viewing direction");
  }
  if (!(c.fovYDegrees > 0.f && c.fovYDegrees < 180.f)) throw FrameError("camera: fovYDegrees out of range");
  return makeCameraFrame(c.eye, c.center, c.up, c.fovYDegrees, view.width, view.height);
}

float clampedRadiusPx(const LensSettings& lens, const CameraFrame& camera) {
  const float maxRadius = 0.5f * static_cast<float>(std::min(camera.width, camera.height));
  return std::clamp(lens.radiusPx, LensSettings::kMinRadiusPx, std::max(maxRadius, LensSettings::kMinRadiusPx));
}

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

}  // namespace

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
  for (int i = 1; i < lens.legCount; ++i) {
    lens.legStartS[i + 1] = lens.legStartS[i] + dot(lens.legPoint[i + 1] - lens.legPoint[i], lens.legDir[i]);
  }
  lens.useFocusTransferFunction = s.focusTransferFunction ? 1 : 0;
  lens.useFocusShading = s.focusShading ? 1 : 0;
  return lens;
}

PickResult pickAt(const Volume& volume, const PreparedFrame& frame, Vec2f px) {
  const MarchResult m =
      withHostSampler(volume, [&](const auto& sampler) { return pickPoint(frame.params, sampler, px.x, px.y); });
  return PickResult{m.hit != 0, m.hitPoint};
}

ResolvedLens resolveLens(const Volume& volume, const RenderView& view) {
  if (!view.lens) throw FrameError("the view has no lens");
  const CameraFrame camera = cameraFrameFor(view);
  ResolvedLens resolved;
  resolved.settings = *view.lens;
  LensSettings& s = resolved.settings;
  if (s.path.size() > static_cast<std::size_t>(kMaxLensWaypoints)) {
    throw FrameError("lens.path: at most " + std::to_string(kMaxLensWaypoints) + " waypoints");
  }
  for (std::size_t i = 0; i < s.path.size(); ++i) {
    const Vec3f w = s.path[i];
    if (!std::isfinite(w.x) || !std::isfinite(w.y) || !std::isfinite(w.z)) {
      throw FrameError("lens.path: waypoint " + std::to_string(i) + " is not finite");
    }
  }
  resolved.radiusPx = clampedRadiusPx(s, camera);
  s.radiusPx = resolved.radiusPx;
  resolved.alpha0Degrees = lensDiskAngleDegrees(camera, resolved.radiusPx);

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
  const std::vector<Vec4f> lut = bakeTransferFunction(view.transferFunction);
  const Vec3f box = volume.extentMm();
  const float voxelMm = minComponent(volume.spacingMm());
  const float fallbackStandoff = kDefaultStandoffFraction * length(box);

  const bool autoStandoff = !s.standoffMm;
  const bool autoFov = !s.fovDegrees;
  TargetRegion region;
  if (autoStandoff || autoFov) region = growTargetRegion(volume, lut, target, axis);
  float fov = std::clamp(s.fovDegrees.value_or(120.f), resolved.alpha0Degrees, 180.f);
  auto standoffFor = [&](float fovDegrees) {
    const SlabHit back = intersectBox(target, -axis, Vec3f{0, 0, 0}, box);
    const float toBoxBorder = std::max(back.tFar, 0.f);
    // The stop point lies on the last leg of the centre line: the one from the eye, or from the last waypoint.
    const Vec3f legStart = s.path.empty() ? camera.eye : s.path.back();
    const float maxMm = std::min(toBoxBorder, kMaxStandoffFractionOfEyeDistance * length(target - legStart));
    return autoStandoffMm(volume, lut, region, target, axis, 0.5f * radiansFromDegrees(fovDegrees), voxelMm, maxMm,
                          std::min(fallbackStandoff, std::max(maxMm, voxelMm)));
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

PreparedFrame prepareFrame(const Volume& volume, const BrickRanges* ranges, const RenderView& view) {
  PreparedFrame f;
  RenderParams& p = f.params;
  p.camera = cameraFrameFor(view);
  p.boxMax = volume.extentMm();
  p.spacingMm = volume.spacingMm();
  p.voxelFromWorld = Vec3f{1.f, 1.f, 1.f} / p.spacingMm;
  p.referenceStepMm = minComponent(p.spacingMm);
  if (!(view.stepVoxels > 0.f)) throw FrameError("stepVoxels must be positive");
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
  const bool skipping = ranges != nullptr && view.emptySpaceSkipping;
  if (skipping) f.occupied = skipTable(*ranges, f.lut);
  correctOpacityForStep(f.lut, stepRatio);
  p.transferFunction = tableView(f.lut);
  p.focusTransferFunction = p.transferFunction;
  if (skipping) p.skip = {f.occupied->data(), ranges->bricks, static_cast<float>(ranges->brickVoxels), 1};
  p.focusSkip = p.skip;

  if (view.lens) {
    f.lens = resolveLens(volume, view);
    p.lens = makeLensFrame(*f.lens, p.camera);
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
