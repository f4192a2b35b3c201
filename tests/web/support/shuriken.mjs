// Finds the session pixel that shows the demo bag's shuriken: projects its visible tip, confirms with /api/v1/pick.
// The layout numbers are those of the demo bag generator (the shuriken's centre, its radius, the default view).

const normalize = (v) => {
  const n = Math.hypot(...v);
  return v.map((c) => c / n);
};
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const sub = (a, b) => a.map((c, i) => c - b[i]);
const distance = (a, b) => Math.hypot(...sub(a, b));

export const SHURIKEN_CENTER = [370, 330, 255];
export const SHURIKEN_RADIUS_MM = 50;

export function visibleTip() {
  const view = normalize([0.3, -1, 0.55]);
  const right = normalize(cross(view.map((c) => -c), [0, 0, 1]));
  return SHURIKEN_CENTER.map((c, i) => c + right[i] * 0.62 * SHURIKEN_RADIUS_MM);
}

export function project(camera, width, height, point) {
  const forward = normalize(sub(camera.center, camera.eye));
  const right = normalize(cross(forward, camera.up));
  const up = cross(right, forward);
  const t = Math.tan((camera.fovYDegrees * Math.PI) / 360);
  const v = sub(point, camera.eye);
  const z = dot(v, forward);
  const x = dot(v, right) / (z * t * (width / height));
  const y = dot(v, up) / (z * t);
  return [(x + 1) * 0.5 * width, (1 - y) * 0.5 * height];
}

async function pick(serverUrl, volume, view, px) {
  const { lens, ...withoutLens } = view;
  const response = await fetch(`${serverUrl}/api/v1/pick`, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ ...withoutLens, volume, px }),
  });
  if (!response.ok) throw new Error(`pick failed: ${response.status} ${await response.text()}`);
  return response.json();
}

export const isOnShuriken = (point) => distance(point, SHURIKEN_CENTER) <= SHURIKEN_RADIUS_MM + 5;
const onShuriken = (result) => result.hit && isOnShuriken(result.point);
const SEARCH_RADIUS_PX = 48;
const SEARCH_STEP_PX = 2;

// The pixel nearest the projected tip whose pick, and its neighbours' picks, land on the shuriken (within its
// radius of its centre), so that a pointer a fraction of a pixel away still selects it. Mugs and a pen hide
// most of the shuriken, more or less of it depending on the demo bag's resolution, hence the search.
const foundPixels = new Map(); // the search's answer for each view, as fresh pages all start from the same view

export async function shurikenPixel(serverUrl, state) {
  const key = JSON.stringify([serverUrl, state.volume, state.view]);
  if (!foundPixels.has(key)) foundPixels.set(key, searchShurikenPixel(serverUrl, state));
  return foundPixels.get(key);
}

async function searchShurikenPixel(serverUrl, state) {
  const { width, height, camera } = state.view;
  const [tx, ty] = project(camera, width, height, visibleTip());
  const offsets = [];
  for (let dy = -SEARCH_RADIUS_PX; dy <= SEARCH_RADIUS_PX; dy += SEARCH_STEP_PX) {
    for (let dx = -SEARCH_RADIUS_PX; dx <= SEARCH_RADIUS_PX; dx += SEARCH_STEP_PX) {
      if (Math.hypot(dx, dy) <= SEARCH_RADIUS_PX) offsets.push([dx, dy]);
    }
  }
  offsets.sort((a, b) => Math.hypot(...a) - Math.hypot(...b));
  const hits = (px) => pick(serverUrl, state.volume, state.view, px).then(onShuriken);
  for (const [dx, dy] of offsets) {
    const px = [Math.round(tx) + dx + 0.5, Math.round(ty) + dy + 0.5];
    if (px[0] < 1 || px[1] < 1 || px[0] > width - 1 || px[1] > height - 1) continue;
    const result = await pick(serverUrl, state.volume, state.view, px);
    if (!onShuriken(result)) continue;
    const neighbours = await Promise.all([[-1, 0], [1, 0], [0, -1], [0, 1]].map(([nx, ny]) => hits([px[0] + nx, px[1] + ny])));
    if (neighbours.every(Boolean)) return { px, point: result.point, projectedTip: [tx, ty] };
  }
  throw new Error(`no pixel within ${SEARCH_RADIUS_PX} px of the projected tip (${tx.toFixed(1)}, ${ty.toFixed(1)}) ` +
                  "picks the shuriken");
}
