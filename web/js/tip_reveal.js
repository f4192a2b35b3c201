// The reveal after a decision scored on a projected threat (PROTOCOL.md 6.6), for a hit and a miss alike: the view
// glides until the threat is in the middle of the frame, the lens opens on it (its opening animated by the server),
// sized to take the whole threat in and see-through inside, and the threat's box is drawn over the frame.
import { add, cameraFrame, dot, projectToScreen, sub } from "./vec3.js";

const SVG_NS = "http://www.w3.org/2000/svg";
// The glide to the threat: this long, in this many camera steps (eased), unless it is well in view already.
const GLIDE_MS = 600;
const GLIDE_STEPS = 12;
// Well in view: its point within this share of the frame around the centre, along each side.
const CENTRED_SHARE = 0.4;
// The lens's radius: the threat's sphere as it projects, times this, within the server's range and at least this.
const LENS_MARGIN = 1.1;
const MIN_LENS_RADIUS_PX = 40;
// At most this long waiting for the server's state after a step.
const STATE_WAIT_MS = 5000;
// The box's 12 edges join corners one bit apart (bits 0, 1, 2: the box's own x, y, z); candidate_tour.js draws
// the candidates' boxes with them too.
export const BOX_EDGES = [];
for (let i = 0; i < 8; i++) {
  for (let bit = 1; bit < 8; bit <<= 1) if (!(i & bit)) BOX_EDGES.push([i, i | bit]);
}

// Draws a box into `group`: a line for each of its edges whose two corners are on screen (`corners` in BOX_EDGES'
// order, null behind the eye), each line naming its corners, and `labelText` above the highest corner, no higher
// than `minLabelY`. Sets the group's edge count (the tests read it) and returns it.
export function drawBoxOutline(group, corners, labelText, minLabelY = -Infinity) {
  let drawn = 0;
  for (const [a, b] of BOX_EDGES) {
    if (!corners[a] || !corners[b]) continue; // behind the eye
    const line = document.createElementNS(SVG_NS, "line");
    line.setAttribute("x1", corners[a][0].toFixed(2));
    line.setAttribute("y1", corners[a][1].toFixed(2));
    line.setAttribute("x2", corners[b][0].toFixed(2));
    line.setAttribute("y2", corners[b][1].toFixed(2));
    line.dataset.corners = `${a},${b}`;
    group.append(line);
    drawn++;
  }
  group.dataset.edges = String(drawn);
  const top = corners.filter(Boolean).sort((p, q) => p[1] - q[1])[0];
  if (top) {
    const label = document.createElementNS(SVG_NS, "text");
    label.setAttribute("x", top[0].toFixed(2));
    label.setAttribute("y", Math.max(top[1] - 6, minLabelY).toFixed(2));
    label.textContent = labelText;
    group.append(label);
  }
  return drawn;
}

const lerp = (a, b, t) => a.map((v, i) => v + (b[i] - v) * t);
const ease = (t) => (t < 0.5 ? 2 * t * t : 1 - 2 * (1 - t) * (1 - t));
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

export class TipReveal {
  // client: the UnveilClient (its camera, lens and state); the Rendering panel's see-through button is used as
  // the screener would use it.
  constructor(client) {
    this.client = client;
    this.tip = null;
    this.run = 0; // a new show() or a hide() ends the steps of the one before
    this.phase = "none"; // "gliding", "opening", "shown", "failed" (the threat could not be shown), "none"
    this.seeThroughSet = false;
  }

  // The scored decision's tip: turn to it, open the lens on it, draw its box; shown until hide().
  async show(tip) {
    const run = ++this.run;
    this.tip = tip;
    this.setPhase("gliding");
    this.client.screener?.drawMarks();
    try {
      await this.glideTo(tip.pointMm, run);
      if (run !== this.run) return;
      this.setPhase("opening");
      // See-through inside the lens, so that a threat among items of its own density stands out; the screener's
      // own focus transfer function, when one is on, stays.
      const enabled = document.getElementById("focus-tf-enabled");
      if (enabled && !enabled.checked) {
        document.getElementById("focus-tf-see-through")?.click();
        this.seeThroughSet = true;
      }
      if (!this.client.openLensOnPoint(tip.pointMm)) throw new Error("the threat is not in view");
      const radiusPx = this.lensRadiusPx(tip);
      if (radiusPx) this.client.batcher.send("lens.radius", { radiusPx });
      await this.waitFor(() => this.client.state?.view.lens, run);
      if (run !== this.run) return;
      this.setPhase("shown");
    } catch (error) {
      if (run !== this.run) return;
      this.setPhase("failed");
      this.client.flash(`The projected threat could not be shown: ${error.message}.`, 5000);
    }
    this.client.screener?.drawMarks();
  }

  // The screener goes on: the box goes, and the see-through set for the reveal with it.
  hide() {
    this.run++;
    this.tip = null;
    this.setPhase("none");
    if (this.seeThroughSet) {
      this.seeThroughSet = false;
      const enabled = document.getElementById("focus-tf-enabled");
      if (enabled?.checked) {
        enabled.checked = false;
        enabled.dispatchEvent(new Event("change"));
      }
    }
    this.client.screener?.drawMarks();
  }

  setPhase(phase) {
    this.phase = phase;
    this.client.stage.dataset.tipReveal = phase;
  }

  // Pans the camera (eye and centre together) until the point is the centre of the view, in eased steps.
  async glideTo(pointMm, run) {
    const state = await this.waitFor(() => this.client.state, run);
    if (!state || run !== this.run) return;
    const { width, height } = state.view;
    const camera = state.view.camera;
    const px = projectToScreen(cameraFrame(camera, width, height), pointMm);
    const centred = px && Math.abs(px[0] / width - 0.5) <= CENTRED_SHARE / 2 && Math.abs(px[1] / height - 0.5) <= CENTRED_SHARE / 2;
    if (centred) return;
    let lastId = 0;
    for (let step = 1; step <= GLIDE_STEPS; step++) {
      if (run !== this.run) return;
      const center = lerp(camera.center, pointMm, ease(step / GLIDE_STEPS));
      const eye = add(camera.eye, sub(center, camera.center));
      lastId = this.client.batcher.send("camera", { eye, center, up: camera.up, fovYDegrees: camera.fovYDegrees }) ?? lastId;
      await sleep(GLIDE_MS / GLIDE_STEPS);
    }
    await this.waitFor(() => (this.client.state?.id ?? 0) >= lastId, run);
  }

  // The threat's sphere at its depth, in session pixels, with a margin, within the server's radius range.
  lensRadiusPx(tip) {
    const state = this.client.state;
    if (!state) return 0;
    const frame = cameraFrame(state.view.camera, state.view.width, state.view.height);
    const depth = dot(sub(tip.pointMm, frame.eye), frame.forward);
    if (!(depth > 0)) return 0;
    const viewPx = ((tip.radiusMm / (depth * frame.tanHalfFovY)) * state.view.height) / 2;
    const sessionPx = viewPx * (this.client.sessionSize.height / state.view.height) * LENS_MARGIN;
    const [lo, hi] = state.lens?.radiusRangePx ?? [MIN_LENS_RADIUS_PX, state.view.height / 2];
    return Math.round(Math.min(hi, Math.max(lo, MIN_LENS_RADIUS_PX, sessionPx)));
  }

  async waitFor(condition, run) {
    const until = Date.now() + STATE_WAIT_MS;
    while (run === this.run && Date.now() < until) {
      const value = condition();
      if (value) return value;
      await sleep(50);
    }
    return condition();
  }

  // Draws the threat's box into the marks' overlay (its viewBox is the view's), for the camera of `frame`.
  draw(svg, frame) {
    if (!this.tip || !frame) return;
    const corners = this.tip.outlineMm.map((corner) => projectToScreen(frame, corner));
    const group = document.createElementNS(SVG_NS, "g");
    group.setAttribute("class", "tip-outline");
    group.dataset.hit = String(this.tip.hit);
    drawBoxOutline(group, corners, `TIP: ${this.tip.title} (${this.tip.hit ? "found" : "missed"})`);
    svg.append(group);
  }

  inspection() {
    return { phase: this.phase, tip: this.tip ? { ...this.tip } : null };
  }
}
