// Frames that once made the renderer loop or crawl: lens paths, targets, stop points and cameras far outside the
// demo bag (up to the protocol's coordinate limit), paths with zero-length legs, a lens centre far off screen.
// Shared by the CPU test (tests/render) and the CUDA one (tests/gpu).
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "render/core/camera.h"
#include "render/demo/demo_bag.h"
#include "render/view/render_view.h"

namespace unveil::test {

constexpr int kBoundedBagSize = 128;
// The protocol's bound on world coordinates (protocol/limits.h).
constexpr float kWorldLimitMm = 1e9f;

struct BoundedFrame {
  std::string name;
  RenderView view;
};

inline RenderView boundedBaseView(int size = 64) {
  RenderView view;
  view.width = size;
  view.height = size;
  view.camera = demoBagDefaultCamera();
  return view;
}

inline LensSettings tipLens(float standoffMm) {
  LensSettings lens;
  lens.centerPx = {32, 32};
  lens.radiusPx = 16;
  lens.target = demoBagLayout().visibleTip;
  lens.standoffMm = standoffMm;
  return lens;
}

// The demo bag at w x h from its default camera, the lens open on its visible tip (radius 0.3 h, standoff 40 mm):
// the frame the cancellation tests of both backends make heavy and stop.
inline RenderView tipLensView(int w, int h) {
  RenderView view;
  view.width = w;
  view.height = h;
  view.camera = demoBagDefaultCamera();
  const CameraFrame cam = makeCameraFrame(view.camera.eye, view.camera.center, view.camera.up,
                                          view.camera.fovYDegrees, w, h);
  LensSettings lens;
  projectToScreen(cam, demoBagLayout().visibleTip, lens.centerPx);
  lens.radiusPx = 0.3f * static_cast<float>(h);
  lens.target = demoBagLayout().visibleTip;
  lens.standoffMm = 40.f;
  view.lens = lens;
  return view;
}

inline std::vector<BoundedFrame> boundedFrames() {
  std::vector<BoundedFrame> frames;
  auto add = [&](std::string name, RenderView view) { frames.push_back({std::move(name), std::move(view)}); };
  const Vec3f tip = demoBagLayout().visibleTip;
  const CameraSettings camera = demoBagDefaultCamera();
  const Vec3f back = normalize(camera.eye - camera.center);

  // The report: a REST render whose lens path runs through two waypoints 1e7 mm away (target picked, standoff
  // automatic).
  RenderView v = boundedBaseView();
  LensSettings reported;
  reported.centerPx = {32, 32};
  reported.radiusPx = 8;
  reported.path = {Vec3f{1e7f, -1e7f, 1e7f}, Vec3f{-1e7f, 1e7f, -1e7f}};
  v.lens = reported;
  add("ReportedFarWaypoints", v);

  v.lens->path = {Vec3f{kWorldLimitMm, -kWorldLimitMm, kWorldLimitMm}, Vec3f{-kWorldLimitMm, kWorldLimitMm, -kWorldLimitMm}};
  v.lens->radiusPx = 24;
  add("WaypointsAtTheLimit", v);

  v = boundedBaseView();
  v.lens = tipLens(30.f);
  v.lens->path = {Vec3f{0.3f * kWorldLimitMm, 0.2f * kWorldLimitMm, -kWorldLimitMm}};
  add("OneFarWaypoint", v);

  v.lens->path.clear();
  for (int i = 0; i < 8; ++i) {
    const float s = (i % 2 ? 1.f : -1.f) * 1e8f;
    v.lens->path.push_back(Vec3f{s, -s, 0.5f * s});
  }
  add("LongZigzagPath", v);

  v = boundedBaseView();
  v.lens = tipLens(30.f);
  v.lens->path = {camera.eye, camera.eye, tip, tip};  // zero-length legs, a zero direction from the eye
  add("DegeneratePath", v);

  v = boundedBaseView();
  v.lens = tipLens(0.f);
  v.lens->target = Vec3f{1e7f, -1e7f, 1e7f};
  v.lens->standoffMm.reset();  // the cone search runs towards a target far outside the volume
  v.lens->fovDegrees.reset();
  add("FarTargetAutomaticLens", v);

  v.lens->target = Vec3f{-kWorldLimitMm, kWorldLimitMm, kWorldLimitMm};
  v.lens->standoffMm = 40.f;
  v.lens->fovDegrees = 120.f;
  add("TargetAtTheLimit", v);

  v = boundedBaseView();
  v.lens = tipLens(kWorldLimitMm);  // the stop point far behind the eye: the fan comes from there
  add("HugeStandoff", v);

  v.lens->path = {tip + Vec3f{0, -150, 60}};
  v.lens->fovDegrees = 180.f;
  add("HugeStandoffAfterAWaypoint", v);

  v = boundedBaseView();
  v.camera.eye = camera.center + back * kWorldLimitMm;
  add("FarCamera", v);

  // So far away and so narrow that the bag fills the view: float positions there are metres off, but end.
  v.camera.fovYDegrees = 2.f * std::atan(400.f / kWorldLimitMm) * 57.29578f;
  add("FarCameraZoomed", v);

  v.lens = tipLens(30.f);
  add("FarCameraZoomedWithLens", v);

  v = boundedBaseView();
  v.lens = tipLens(30.f);
  v.lens->centerPx = {1e6f, -1e6f};
  v.lens->radiusPx = 4096.f;
  add("LensCentreFarOffScreen", v);

  v = boundedBaseView();
  v.camera.eye = Vec3f{300, 300, 290};
  v.camera.center = v.camera.eye + Vec3f{0.3f, 1.f, -0.1f};
  v.camera.fovYDegrees = 90.f;
  v.lens = tipLens(30.f);
  v.lens->fovDegrees = 180.f;
  add("EyeInsideTheVolume", v);

  // The finest step prepareFrame takes, on a small image, with a far path.
  v = boundedBaseView(16);
  v.stepVoxels = 1.f / 64.f;
  v.lens = tipLens(30.f);
  v.lens->centerPx = {8, 8};
  v.lens->radiusPx = 8;
  v.lens->path = {Vec3f{1e7f, 0, 0}};
  add("FinestStepFarPath", v);
  return frames;
}

}  // namespace unveil::test
