// Mouse, wheel, keyboard and touch bindings of the frame view (the paper's interactions, see the help overlay).
const ORBIT_DEGREES_PER_PX = 0.35;
const ROTATE_DEGREES_PER_PX = 0.25;
const WHEEL_PX_PER_NOTCH = 100;
const ZOOM_PER_NOTCH = 1.12;
const RADIUS_PX_PER_NOTCH = 12;
const ATTRACTION_PER_NOTCH = 0.05;
const FOV_DEGREES_PER_NOTCH = 5;
const FOCUS_STEP_PX = 8;
const FOCUS_STEP_MM = 6;
const FAST_STEP_FACTOR = 5;
// Double clicks and double taps are recognised here, from pointer events, the same way in every browser.
const DOUBLE_CLICK_MS = 450;
const CLICK_MAX_MS = 350;
const CLICK_SLOP_PX = 5;
const DOUBLE_TAP_SLOP_PX = 24;

// Wheel distance in notches, whatever unit the browser reports it in (pixels, lines or pages).
function wheelNotches(event) {
  // With Shift, some browsers turn a vertical wheel into a horizontal one.
  const delta = event.deltaY !== 0 ? event.deltaY : event.deltaX;
  const unit = event.deltaMode === 1 ? 33 : event.deltaMode === 2 ? 600 : 1;
  return (delta * unit) / WHEEL_PX_PER_NOTCH;
}

// Keys that steer the lens; they act while the frame view (or nothing in particular) has the focus.
const FOCUS_KEYS = {
  ArrowLeft: [-1, 0, 0],
  ArrowRight: [1, 0, 0],
  ArrowUp: [0, -1, 0],
  ArrowDown: [0, 1, 0],
  PageUp: [0, 0, 1],
  PageDown: [0, 0, -1],
};

export function isTextEntry(element) {
  if (!element) return false;
  const tag = element.tagName;
  return tag === "INPUT" || tag === "SELECT" || tag === "TEXTAREA" || element.isContentEditable;
}

function isToggleOrSlider(element) {
  return element.tagName === "INPUT" && ["range", "checkbox", "radio", "button"].includes(element.type);
}

export class InputBindings {
  // actions: see the methods called below (the client provides them).
  constructor(stage, actions) {
    this.stage = stage;
    this.actions = actions;
    this.drag = null; // { mode: "orbit" | "pan" | "rotate", pointerId, x, y }
    this.touches = new Map(); // pointerId -> { x, y }
    this.pinch = null;
    this.lastTap = null;
    this.hadPinch = false; // a two-finger gesture is not a tap, even when a finger lifts without moving

    stage.addEventListener("pointerdown", (e) => this.onPointerDown(e));
    stage.addEventListener("pointermove", (e) => this.onPointerMove(e));
    stage.addEventListener("pointerup", (e) => this.onPointerUp(e));
    stage.addEventListener("pointercancel", (e) => this.onPointerUp(e));
    stage.addEventListener("lostpointercapture", (e) => this.onPointerUp(e));
    stage.addEventListener("wheel", (e) => this.onWheel(e), { passive: false });
    stage.addEventListener("dblclick", (e) => e.preventDefault());
    stage.addEventListener("contextmenu", (e) => e.preventDefault());
    // The middle button would start the browser's autoscroll.
    stage.addEventListener("mousedown", (e) => {
      if (e.button === 1) e.preventDefault();
    });
    stage.addEventListener("auxclick", (e) => e.preventDefault());
    document.addEventListener("keydown", (e) => this.onKeyDown(e));
  }

  onPointerDown(event) {
    this.stage.focus({ preventScroll: true, focusVisible: false });
    if (event.pointerType === "touch") {
      this.onTouchDown(event);
      return;
    }
    if (this.drag) return;
    let mode = null;
    if (event.button === 0) mode = event.ctrlKey || event.metaKey ? "pan" : "orbit";
    else if (event.button === 1) mode = "pan";
    else if (event.button === 2) mode = "rotate";
    if (!mode) return;
    event.preventDefault();
    this.drag = { mode, pointerId: event.pointerId, x: event.clientX, y: event.clientY, startX: event.clientX,
                  startY: event.clientY, at: performance.now() };
    this.stage.setPointerCapture(event.pointerId);
    this.stage.classList.add("dragging");
  }

  onPointerMove(event) {
    if (event.pointerType === "touch") {
      this.onTouchMove(event);
      return;
    }
    const drag = this.drag;
    if (!drag || drag.pointerId !== event.pointerId) return;
    const scale = this.actions.pixelScale();
    const dx = (event.clientX - drag.x) * scale;
    const dy = (event.clientY - drag.y) * scale;
    drag.x = event.clientX;
    drag.y = event.clientY;
    if (dx === 0 && dy === 0) return;
    if (drag.mode === "orbit") this.actions.orbit(dx * ORBIT_DEGREES_PER_PX, dy * ORBIT_DEGREES_PER_PX);
    else if (drag.mode === "pan") this.actions.pan(dx, dy);
    else this.actions.rotateLens(dx * ROTATE_DEGREES_PER_PX, -dy * ROTATE_DEGREES_PER_PX);
  }

  onPointerUp(event) {
    if (event.pointerType === "touch") {
      this.onTouchUp(event);
      return;
    }
    const drag = this.drag;
    if (!drag || drag.pointerId !== event.pointerId) return;
    this.drag = null;
    this.stage.classList.remove("dragging");
    if (this.stage.hasPointerCapture(event.pointerId)) this.stage.releasePointerCapture(event.pointerId);
    const isClick = event.type === "pointerup" && drag.mode === "orbit" && performance.now() - drag.at < CLICK_MAX_MS &&
      Math.hypot(event.clientX - drag.startX, event.clientY - drag.startY) < CLICK_SLOP_PX;
    if (isClick) this.noteTap(event, CLICK_SLOP_PX * 2);
    else this.lastTap = null;
  }

  // A second click or tap soon after the first, near it, opens the lens there.
  noteTap(event, slopPx) {
    const now = performance.now();
    const last = this.lastTap;
    if (last && now - last.at < DOUBLE_CLICK_MS && Math.hypot(event.clientX - last.x, event.clientY - last.y) < slopPx) {
      this.lastTap = null;
      const px = this.actions.toSessionPx(event.clientX, event.clientY);
      if (event.shiftKey && this.actions.placeMark?.(px)) return;
      this.actions.selectLens(px);
    } else {
      this.lastTap = { at: now, x: event.clientX, y: event.clientY };
    }
  }

  onWheel(event) {
    event.preventDefault();
    const notches = wheelNotches(event);
    if (notches === 0) return;
    if (event.shiftKey) {
      this.actions.changeAttraction(-notches * ATTRACTION_PER_NOTCH);
    } else if (event.altKey) {
      this.actions.changeFov(-notches * FOV_DEGREES_PER_NOTCH);
    } else {
      const px = this.actions.toSessionPx(event.clientX, event.clientY);
      if (this.actions.isInsideLens(px)) this.actions.changeRadius(-notches * RADIUS_PX_PER_NOTCH);
      else this.actions.zoom(Math.pow(ZOOM_PER_NOTCH, -notches));
    }
  }

  onKeyDown(event) {
    if (event.defaultPrevented) return;
    const target = event.target;
    const fromStage = target === this.stage || target === document.body || target === document.documentElement;
    if (event.key === "?" && !isTextEntry(target)) {
      event.preventDefault();
      this.actions.toggleHelp();
      return;
    }
    if (this.actions.isHelpOpen()) return;
    // Escape closes the lens from anywhere but a text field or a list (which use it themselves).
    if (event.key === "Escape" && (fromStage || !isTextEntry(target) || isToggleOrSlider(target))) {
      event.preventDefault();
      this.actions.closeLens();
      return;
    }
    if (!fromStage) return;
    const step = FOCUS_KEYS[event.key];
    if (step && !event.ctrlKey && !event.altKey && !event.metaKey) {
      event.preventDefault();
      const factor = event.shiftKey ? FAST_STEP_FACTOR : 1;
      this.actions.moveFocalPoint(
        step[0] * FOCUS_STEP_PX * factor,
        step[1] * FOCUS_STEP_PX * factor,
        step[2] * FOCUS_STEP_MM * factor,
      );
    }
  }

  // ---- Touch: one finger orbits, two pinch (zoom) and pan, a double tap opens the lens ----

  onTouchDown(event) {
    event.preventDefault();
    this.stage.setPointerCapture(event.pointerId);
    this.touches.set(event.pointerId, { x: event.clientX, y: event.clientY, startX: event.clientX,
                                        startY: event.clientY, at: performance.now() });
    if (this.touches.size === 2) {
      this.pinch = this.pinchGeometry();
      this.hadPinch = true;
    }
  }

  pinchGeometry() {
    const [a, b] = [...this.touches.values()];
    return { distance: Math.hypot(a.x - b.x, a.y - b.y), x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 };
  }

  onTouchMove(event) {
    const touch = this.touches.get(event.pointerId);
    if (!touch) return;
    const scale = this.actions.pixelScale();
    const dx = (event.clientX - touch.x) * scale;
    const dy = (event.clientY - touch.y) * scale;
    touch.x = event.clientX;
    touch.y = event.clientY;
    if (this.touches.size === 1) {
      if (dx !== 0 || dy !== 0) this.actions.orbit(dx * ORBIT_DEGREES_PER_PX, dy * ORBIT_DEGREES_PER_PX);
    } else if (this.touches.size === 2 && this.pinch) {
      const now = this.pinchGeometry();
      if (this.pinch.distance > 0 && now.distance > 0) {
        const factor = now.distance / this.pinch.distance;
        if (Math.abs(factor - 1) > 1e-3) this.actions.zoom(factor);
      }
      const panX = (now.x - this.pinch.x) * scale;
      const panY = (now.y - this.pinch.y) * scale;
      if (panX !== 0 || panY !== 0) this.actions.pan(panX, panY);
      this.pinch = now;
    }
  }

  onTouchUp(event) {
    const touch = this.touches.get(event.pointerId);
    if (!touch) return;
    this.touches.delete(event.pointerId);
    if (this.touches.size < 2) this.pinch = null;
    const moved = Math.hypot(event.clientX - touch.startX, event.clientY - touch.startY);
    const isTap = event.type === "pointerup" && moved < DOUBLE_TAP_SLOP_PX / 2 && performance.now() - touch.at < CLICK_MAX_MS;
    if (!isTap || this.touches.size > 0 || this.hadPinch) {
      if (this.touches.size === 0) this.hadPinch = false;
      if (!isTap) this.lastTap = null;
      return;
    }
    this.noteTap(event, DOUBLE_TAP_SLOP_PX);
  }
}
