// The renderer's own description of a frame: camera, transfer functions, shading, lens. Host-side types.
#pragma once

#include <optional>
#include <vector>

#include "render/core/lens.h"
#include "render/core/transfer_function.h"
#include "render/core/vec_math.h"
#include "render/view/transfer_function_points.h"

namespace unveil {

struct CameraSettings {
  Vec3f eye;
  Vec3f center;
  Vec3f up{0.f, 0.f, 1.f};
  float fovYDegrees = 40.f;
};

struct LensSettings {
  static constexpr float kDefaultRadiusPx = 120.f;
  static constexpr float kMinRadiusPx = 8.f;
  Vec2f centerPx;
  float radiusPx = kDefaultRadiusPx;
  std::optional<Vec3f> target;       // empty: picked at centerPx
  // Where the target's own matter may lie (the tour's candidate, padded): matter of its material that touches it
  // beyond this box is an occluder like any other. Empty: the target is as far as its material runs on.
  std::optional<BoxMm> targetBoundsMm;
  float attraction = 1.f;
  std::optional<float> fovDegrees = 120.f;  // empty: auto field of view
  float yawDegrees = 0.f;
  float pitchDegrees = 0.f;
  std::optional<float> standoffMm;  // empty: auto standoff
  LensFalloff falloff = kFalloffSmooth;
  float innerRadius = 0.8f;
  float progress = 1.f;             // animation time fraction in [0, 1]; easing is applied by the renderer
  std::vector<Vec3f> path;          // waypoints between the eye side and the target
  std::optional<TransferFunction> focusTransferFunction;
  std::optional<ShadingParams> focusShading;
};

struct RenderView {
  int width = 800;
  int height = 600;
  CameraSettings camera;
  TransferFunction transferFunction = transferFunctionPreset("baggage");
  ShadingParams shading;
  float stepVoxels = 0.5f;
  Vec3f background;
  std::optional<LensSettings> lens;
  bool emptySpaceSkipping = true;
};

}  // namespace unveil
