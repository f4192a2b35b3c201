// Small vector arithmetic and the server's pinhole camera, to project world points to session pixels.
export const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
export const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
export const length = (a) => Math.hypot(a[0], a[1], a[2]);
export const normalize = (a) => {
  const n = length(a);
  return n > 0 ? scale(a, 1 / n) : [0, 0, 0];
};

// The camera's axes as the renderer builds them (forward, right = forward x up, up = right x forward).
export function cameraFrame(camera, width, height) {
  const forward = normalize(sub(camera.center, camera.eye));
  const right = normalize(cross(forward, camera.up ?? [0, 0, 1]));
  const up = cross(right, forward);
  const tanHalfFovY = Math.tan(((camera.fovYDegrees ?? 40) * Math.PI) / 360);
  return { eye: camera.eye, forward, right, up, tanHalfFovY, width, height, aspect: width / height };
}

// Pixel position of a world point (0, 0 top-left, y down), or null behind the eye.
export function projectToScreen(frame, point) {
  const v = sub(point, frame.eye);
  const z = dot(v, frame.forward);
  if (z <= 0) return null;
  const x = dot(v, frame.right) / (z * frame.tanHalfFovY * frame.aspect);
  const y = dot(v, frame.up) / (z * frame.tanHalfFovY);
  return [(x + 1) * 0.5 * frame.width, (1 - y) * 0.5 * frame.height];
}

// Where the server's lens.focus command moves `point` (screen step at the point's depth, then along the eye ray).
export function moveFocalPoint(camera, height, point, dxPx, dyPx, dDepthMm) {
  const frame = cameraFrame(camera, height, height);
  const depth = Math.max(dot(sub(point, camera.eye), frame.forward), 1e-3);
  const mmPerPx = (2 * depth * frame.tanHalfFovY) / Math.max(height, 1);
  let moved = add(point, add(scale(frame.right, dxPx * mmPerPx), scale(frame.up, -dyPx * mmPerPx)));
  const ray = sub(moved, camera.eye);
  if (length(ray) > 0) moved = add(moved, scale(normalize(ray), dDepthMm));
  return moved;
}

// The lens.focus step that takes a focal point `from` to `to` under `camera` (inverse of moveFocalPoint).
export function focusStepBetween(camera, width, height, from, to) {
  const frame = cameraFrame(camera, width, height);
  const a = projectToScreen(frame, from);
  const b = projectToScreen(frame, to);
  if (!a || !b) return null;
  const dxPx = b[0] - a[0];
  const dyPx = b[1] - a[1];
  const moved = moveFocalPoint(camera, height, from, dxPx, dyPx, 0);
  const dDepthMm = length(sub(to, camera.eye)) - length(sub(moved, camera.eye));
  return { dxPx, dyPx, dDepthMm };
}
