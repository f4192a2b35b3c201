// Pinhole camera: the frame built from eye/center/up and the primary ray through a pixel.
#pragma once

#include "render/core/vec_math.h"

namespace unveil {

// worldFromCamera as three orthonormal axes; pixel (0,0) is top-left, y grows downward.
struct CameraFrame {
  Vec3f eye;
  Vec3f forward;
  Vec3f right;
  Vec3f up;
  float tanHalfFovY = 0.f;
  float aspect = 1.f;  // width / height
  int width = 0;
  int height = 0;
};

// Host-side construction; the caller validates that up is not parallel to center - eye.
inline CameraFrame makeCameraFrame(Vec3f eye, Vec3f center, Vec3f upHint, float fovYDegrees, int width, int height) {
  CameraFrame c;
  c.eye = eye;
  c.forward = normalize(center - eye);
  c.right = normalize(cross(c.forward, upHint));
  c.up = cross(c.right, c.forward);
  c.tanHalfFovY = tanf(radiansFromDegrees(fovYDegrees) * 0.5f);
  c.width = width;
  c.height = height;
  c.aspect = static_cast<float>(width) / static_cast<float>(height);
  return c;
}

// Focal length in pixels: the distance of the image plane at which one unit is one pixel.
UNVEIL_HD float focalLengthPx(const CameraFrame& c) { return 0.5f * static_cast<float>(c.height) / c.tanHalfFovY; }

// Unit direction through the image point (px, py) in pixel units (pixel centres at +0.5).
UNVEIL_HD Vec3f rayDirection(const CameraFrame& c, float px, float py) {
  const float ndcX = (2.f * px / static_cast<float>(c.width) - 1.f) * c.aspect * c.tanHalfFovY;
  const float ndcY = (1.f - 2.f * py / static_cast<float>(c.height)) * c.tanHalfFovY;
  return normalize(c.forward + c.right * ndcX + c.up * ndcY);
}

// Where a world point lands on screen (pixel units); false when it is behind the eye.
UNVEIL_HD bool projectToScreen(const CameraFrame& c, Vec3f p, Vec2f& px) {
  const Vec3f v = p - c.eye;
  const float z = dot(v, c.forward);
  if (z <= 0.f) return false;
  const float x = dot(v, c.right) / (z * c.tanHalfFovY * c.aspect);
  const float y = dot(v, c.up) / (z * c.tanHalfFovY);
  px.x = (x + 1.f) * 0.5f * static_cast<float>(c.width);
  px.y = (1.f - y) * 0.5f * static_cast<float>(c.height);
  return true;
}

}  // namespace unveil
