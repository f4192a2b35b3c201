// Relative camera and focal-point moves driven by pointer and keyboard steps (orbit, pan, zoom, lens focus).
#pragma once

#include "render/frame.h"
#include "render/view/render_view.h"

namespace unveil::session {

// Turns the eye around the centre: yaw about the camera's up hint, pitch about its right axis. Pitch stops a
// degree short of the up hint so that the camera frame stays defined.
CameraSettings orbitCamera(const CameraSettings& camera, float dYawDegrees, float dPitchDegrees);
// Moves eye and centre in the image plane so that the content at the centre's depth follows the pointer.
CameraSettings panCamera(const CameraSettings& camera, float dxPx, float dyPx, int heightPx);
// Divides the eye's distance to the centre by factor (> 1: closer), kept within [1e-3, 1e9] mm.
CameraSettings zoomCamera(const CameraSettings& camera, float factor);
// Moves a world point by screen pixels at its own depth, and by dDepthMm along the ray from the eye.
Vec3f moveFocalPoint(const CameraSettings& camera, int heightPx, Vec3f point, float dxPx, float dyPx,
                     float dDepthMm);

}  // namespace unveil::session
