// The Lens panel: a control for every lens setting the session can change, and a readout of the others.
const FOCUS_BUTTON_STEPS = {
  left: [-8, 0, 0],
  right: [8, 0, 0],
  up: [0, -8, 0],
  down: [0, 8, 0],
  farther: [0, 0, 6],
  nearer: [0, 0, -6],
};
// A slider the user moved this recently is not overwritten by the server's state.
const USER_HOLD_MS = 600;

const byId = (id) => document.getElementById(id);
// How the panel names the path kinds of the state's lens.path (PROTOCOL.md 5.3).
const PATH_KIND_LABELS = {
  straight: "straight axis",
  "through-gap": "through the gap",
  searched: "searched",
  user: "your path",
  "no-free-path": "no free path",
};
const format3 = (v) => v.map((c) => c.toFixed(1)).join(", ");

export class LensPanel {
  // actions: { openAtCentre(), close(), setRadius(px), setAttraction(a), setFov(deg | "auto"),
  //            rotateBy(dYaw, dPitch), moveFocalPoint(dx, dy, dDepth) }
  constructor(actions) {
    this.actions = actions;
    this.touchedAt = new Map();
    this.yaw = 0;
    this.pitch = 0;
    this.sliders = {
      radius: byId("lens-radius"),
      attraction: byId("lens-attraction"),
      fov: byId("lens-fov"),
      yaw: byId("lens-yaw"),
      pitch: byId("lens-pitch"),
    };
    this.outputs = {
      radius: byId("lens-radius-value"),
      attraction: byId("lens-attraction-value"),
      fov: byId("lens-fov-value"),
      yaw: byId("lens-yaw-value"),
      pitch: byId("lens-pitch-value"),
    };
    this.fovAuto = byId("lens-fov-auto");
    this.status = byId("lens-status");
    this.pathWarning = byId("lens-path-warning");
    this.closeButton = byId("lens-close");
    this.focusButtons = [...document.querySelectorAll("[data-focus-move]")];

    byId("lens-open-center").addEventListener("click", () => actions.openAtCentre());
    this.closeButton.addEventListener("click", () => actions.close());
    this.onSlider("radius", (v) => actions.setRadius(v));
    this.onSlider("attraction", (v) => actions.setAttraction(v));
    this.onSlider("fov", (v) => {
      this.fovAuto.checked = false;
      actions.setFov(v);
    });
    this.onSlider("yaw", (v) => {
      const delta = v - this.yaw;
      this.yaw = v;
      if (delta !== 0) actions.rotateBy(delta, 0);
    });
    this.onSlider("pitch", (v) => {
      const delta = v - this.pitch;
      this.pitch = v;
      if (delta !== 0) actions.rotateBy(0, delta);
    });
    this.fovAuto.addEventListener("change", () => {
      this.touchedAt.set("fov", performance.now());
      actions.setFov(this.fovAuto.checked ? "auto" : Number(this.sliders.fov.value));
    });
    for (const button of this.focusButtons) {
      button.addEventListener("click", () => {
        const step = FOCUS_BUTTON_STEPS[button.dataset.focusMove];
        actions.moveFocalPoint(...step);
      });
    }
    this.show(null, { width: 800, height: 600 });
  }

  onSlider(name, apply) {
    const slider = this.sliders[name];
    slider.addEventListener("input", () => {
      this.touchedAt.set(name, performance.now());
      this.outputs[name].value = this.formatValue(name, Number(slider.value));
      apply(Number(slider.value));
    });
  }

  formatValue(name, value) {
    return name === "attraction" ? value.toFixed(2) : String(Math.round(value));
  }

  recentlyTouched(name) {
    return performance.now() - (this.touchedAt.get(name) ?? -Infinity) < USER_HOLD_MS;
  }

  setSlider(name, value) {
    if (this.recentlyTouched(name)) return;
    this.sliders[name].value = String(value);
    this.outputs[name].value = this.formatValue(name, value);
  }

  // lens: the state's lens (or null), with `fovAuto`; view: the state's view (for the radius range); path: the
  // state's lens.path (the path in use), when the server sends one.
  show(lens, view, fovAuto = false, path = null) {
    const open = Boolean(lens);
    for (const slider of Object.values(this.sliders)) slider.disabled = !open;
    this.fovAuto.disabled = !open;
    this.closeButton.disabled = !open;
    for (const button of this.focusButtons) button.disabled = !open;
    this.sliders.radius.max = String(Math.max(8, Math.floor(Math.min(view.width, view.height) / 2)));
    const set = (id, text) => (byId(id).textContent = text);
    if (!open) {
      this.status.textContent = "No lens. Double-click an object, or open one at the centre.";
      for (const id of ["lens-center-value", "lens-target-value", "lens-standoff-value", "lens-falloff-value",
                        "lens-inner-value", "lens-path-value"]) set(id, "—");
      byId("lens-path-value").dataset.kind = "";
      this.pathWarning.hidden = true;
      return;
    }
    this.status.textContent = "Lens open.";
    this.setSlider("radius", Math.round(lens.radiusPx));
    this.setSlider("attraction", lens.attraction);
    if (typeof lens.fovDegrees === "number") this.setSlider("fov", lens.fovDegrees);
    if (!this.recentlyTouched("fov")) this.fovAuto.checked = fovAuto;
    if (!this.recentlyTouched("yaw")) this.yaw = lens.yawDegrees;
    if (!this.recentlyTouched("pitch")) this.pitch = lens.pitchDegrees;
    this.setSlider("yaw", lens.yawDegrees);
    this.setSlider("pitch", lens.pitchDegrees);
    set("lens-center-value", `${lens.centerPx[0].toFixed(0)}, ${lens.centerPx[1].toFixed(0)} px`);
    set("lens-target-value", lens.target ? format3(lens.target) : "picked");
    set("lens-standoff-value", typeof lens.standoff === "number" ? lens.standoff.toFixed(1) : String(lens.standoff));
    set("lens-falloff-value", lens.falloff);
    set("lens-inner-value", lens.innerRadius.toFixed(2));
    const kind = path?.kind ?? (Array.isArray(lens.path) && lens.path.length ? "user" : "straight");
    const waypoints = path?.waypoints ?? (Array.isArray(lens.path) ? lens.path : []);
    const label = PATH_KIND_LABELS[kind] ?? kind;
    const pathValue = byId("lens-path-value");
    pathValue.textContent = waypoints.length ? `${label} (${waypoints.length} waypoint${waypoints.length > 1 ? "s" : ""})`
                                             : label;
    pathValue.dataset.kind = kind;
    // Nothing free reaches the target: the lens keeps its last free path and shows what blocks it.
    this.pathWarning.hidden = kind !== "no-free-path";
    this.pathWarning.textContent = kind === "no-free-path"
      ? "No free path reaches the target from here; the lens keeps its last free path and shows what is in front."
      : "";
  }
}
