// The server's transfer-function presets (PROTOCOL.md 3.3) as control points, so the editor can show and edit them.
// Keep in step with the server's preset table: the server does not publish the points of its presets.
const point = (value, r, g, b, a) => ({ value, rgba: [r, g, b, a] });

export const PRESETS = Object.freeze({
  baggage: [
    point(0.0, 0, 0, 0, 0), point(0.08, 0, 0, 0, 0), point(0.12, 0.95, 0.55, 0.15, 0.01),
    point(0.3, 1.0, 0.6, 0.1, 0.03), point(0.4, 0.9, 0.7, 0.2, 0.04), point(0.46, 0.35, 0.95, 0.35, 0.55),
    point(0.62, 0.3, 1.0, 0.4, 0.65), point(0.72, 0.25, 0.6, 1.0, 0.8), point(1.0, 0.2, 0.45, 1.0, 0.95),
  ],
  "ct-bone": [
    point(0.0, 0, 0, 0, 0), point(0.3, 0.55, 0.25, 0.15, 0), point(0.4, 0.85, 0.45, 0.35, 0.02),
    point(0.55, 0.95, 0.85, 0.7, 0.25), point(1.0, 1.0, 1.0, 0.95, 0.8),
  ],
  grayscale: [point(0.0, 0, 0, 0, 0), point(1.0, 1, 1, 1, 0.5)],
});

export const PRESET_NAMES = Object.freeze(Object.keys(PRESETS));

export function presetPoints(name) {
  const points = PRESETS[name];
  return points ? points.map((p) => ({ value: p.value, rgba: [...p.rgba] })) : null;
}

// The preset whose points these are (within float rounding), or null: the server may write a preset back as points.
export function presetNameOf(points) {
  const close = (a, b) => Math.abs(a - b) < 1e-5;
  for (const [name, preset] of Object.entries(PRESETS)) {
    if (preset.length === points.length && preset.every((p, i) =>
      close(p.value, points[i].value) && p.rgba.every((c, k) => close(c, points[i].rgba[k])))) return name;
  }
  return null;
}

// A transfer function of the protocol ({preset} or {points}) as editable points.
export function pointsOf(transferFunction) {
  if (!transferFunction) return presetPoints("baggage");
  if (transferFunction.preset) return presetPoints(transferFunction.preset) ?? presetPoints("baggage");
  return transferFunction.points.map((p) => ({ value: p.value, rgba: [...p.rgba] }));
}

// The colour and opacity at `value`, interpolated as the renderer does (held constant beyond the ends).
export function sampleAt(points, value) {
  if (points.length === 0) return [0, 0, 0, 0];
  if (value <= points[0].value) return [...points[0].rgba];
  const last = points[points.length - 1];
  if (value >= last.value) return [...last.rgba];
  for (let i = 1; i < points.length; i++) {
    const hi = points[i];
    if (value <= hi.value) {
      const lo = points[i - 1];
      const t = (value - lo.value) / (hi.value - lo.value);
      return lo.rgba.map((c, k) => c + (hi.rgba[k] - c) * t);
    }
  }
  return [...last.rgba];
}
