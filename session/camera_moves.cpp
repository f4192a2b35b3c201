// Camera arithmetic for sessions; the frame's axes come from the renderer's own camera construction.
#include "session/camera_moves.h"

#include <algorithm>
#include <cmath>

#include "render/core/camera.h"

namespace unveil::session {

namespace {
constexpr float kPoleMarginDegrees = 1.f;
constexpr float kMinDistanceMm = 1e-3f;
constexpr float kMaxDistanceMm = 1e9f;

CameraFrame frameOf(const CameraSettings& c, int heightPx) {
  return makeCameraFrame(c.eye, c.center, c.up, c.fovYDegrees, std::max(heightPx, 1), std::max(heightPx, 1));
}

// World millimetres per pixel at `depth` in front of the eye.
float mmPerPx(const CameraSettings& c, int heightPx, float depth) {
  return 2.f * depth * std::tan(radiansFromDegrees(c.fovYDegrees) * 0.5f) / static_cast<float>(std::max(heightPx, 1));
}
}  // namespace

CameraSettings orbitCamera(const CameraSettings& camera, float dYawDegrees, float dPitchDegrees) {
  CameraSettings out = camera;
  const Vec3f up = normalize(camera.up);
  Vec3f offset = camera.eye - camera.center;
  const float distance = length(offset);
  offset = rotateAbout(offset, up, radiansFromDegrees(-dYawDegrees));
  const Vec3f right = normalize(cross(normalize(-offset), up));
  // Polar angle of the offset from the up hint; the pitch may bring it close to, never onto, the pole.
  const float polar = degreesFromRadians(std::acos(std::clamp(dot(normalize(offset), up), -1.f, 1.f)));
  const float target = std::clamp(polar - dPitchDegrees, kPoleMarginDegrees, 180.f - kPoleMarginDegrees);
  offset = rotateAbout(offset, right, radiansFromDegrees(target - polar));
  out.eye = camera.center + normalize(offset) * distance;
  return out;
}

CameraSettings panCamera(const CameraSettings& camera, float dxPx, float dyPx, int heightPx) {
  const CameraFrame frame = frameOf(camera, heightPx);
  const float scale = mmPerPx(camera, heightPx, length(camera.center - camera.eye));
  // Content follows the pointer, so the camera moves the opposite way; screen y grows downward.
  const Vec3f shift = frame.right * (-dxPx * scale) + frame.up * (dyPx * scale);
  CameraSettings out = camera;
  out.eye = camera.eye + shift;
  out.center = camera.center + shift;
  return out;
}

CameraSettings zoomCamera(const CameraSettings& camera, float factor) {
  CameraSettings out = camera;
  const Vec3f offset = camera.eye - camera.center;
  const float distance = std::clamp(length(offset) / factor, kMinDistanceMm, kMaxDistanceMm);
  out.eye = camera.center + normalize(offset) * distance;
  return out;
}

Vec3f moveFocalPoint(const CameraSettings& camera, int heightPx, Vec3f point, float dxPx, float dyPx,
                     float dDepthMm) {
  const CameraFrame frame = frameOf(camera, heightPx);
  const float depth = std::max(dot(point - camera.eye, frame.forward), kMinDistanceMm);
  const float scale = mmPerPx(camera, heightPx, depth);
  Vec3f moved = point + frame.right * (dxPx * scale) - frame.up * (dyPx * scale);
  const Vec3f ray = moved - camera.eye;
  if (length(ray) > 0.f) moved = moved + normalize(ray) * dDepthMm;
  return moved;
}

}  // namespace unveil::session
