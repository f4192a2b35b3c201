// Editor of one transfer function: presets (the server's, and the luggage palette at the scan's calibration when the
// volume has one), and control points dragged over the volume's histogram.
import { PRESET_NAMES, pointsOf, presetNameOf, presetPoints, sampleAt } from "./transfer_function_presets.js";

const HIT_RADIUS_PX = 9;
const MIN_VALUE_GAP = 0.002;
const MAX_POINTS = 256;
// The scan's own palette (GET /api/v1/volumes/{id} calibration.transferFunction), listed while the volume has one.
const SCAN_PRESET = "luggage";
// How close two points' values and colours are to count as the same (the state writes floats back as doubles).
const SAME_POINT = 1e-4;

let editorCount = 0;

const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));
const round = (v, digits = 4) => Number(v.toFixed(digits));
const toHex = (rgb) =>
  "#" + rgb.slice(0, 3).map((c) => Math.round(clamp(c, 0, 1) * 255).toString(16).padStart(2, "0")).join("");
const fromHex = (hex) => [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255);
const copyPoints = (points) => points.map((p) => ({ value: p.value, rgba: [...p.rgba] }));
const samePoints = (a, b) => a.length === b.length && a.every((p, i) =>
  Math.abs(p.value - b[i].value) < SAME_POINT && p.rgba.every((c, k) => Math.abs(c - b[i].rgba[k]) < SAME_POINT));
const cssColour = (rgba, alpha = 1) =>
  `rgba(${rgba.slice(0, 3).map((c) => Math.round(clamp(c, 0, 1) * 255)).join(",")},${alpha})`;

// Opacities are small for most materials, so the vertical axis is a square-root scale.
const opacityToY = (opacity) => 1 - Math.sqrt(clamp(opacity, 0, 1));
const yToOpacity = (y) => Math.pow(1 - clamp(y, 0, 1), 2);

export class TransferFunctionEditor {
  // onChange(transferFunction) gets {preset} or {points}, as a session command carries them; onPresetChosen(name)
  // runs when the user picks a preset from the list.
  constructor(container, { name, onChange, onPresetChosen }) {
    const id = `tf-${++editorCount}`;
    this.onChange = onChange;
    this.onPresetChosen = onPresetChosen;
    this.scanPoints = null; // the scan's luggage palette, or null
    this.points = presetPoints("baggage");
    this.presetName = "baggage";
    this.selected = 0;
    this.dragging = null;
    this.histogram = null;
    this.enabled = true;

    container.classList.add("tf-editor");
    container.innerHTML = `
      <label for="${id}-preset">Preset</label>
      <select id="${id}-preset">
        <option value="${SCAN_PRESET}" hidden disabled>luggage (the scan's calibration)</option>
        ${PRESET_NAMES.map((n) => `<option value="${n}">${n}</option>`).join("")}
        <option value="custom" disabled>custom (edited)</option>
      </select>
      <canvas id="${id}-canvas" tabindex="0" role="img"
        aria-label="${name}: control points over the volume's histogram. Horizontal: value; vertical: opacity."
        aria-describedby="${id}-hint"></canvas>
      <p class="detail" id="${id}-hint">Drag a point; click to add one. With the editor focused: arrow keys move the
        selected point, [ and ] select another, Delete removes it. Opacity is on a square-root scale.</p>
      <div class="tf-point-fields" role="group" aria-label="${name}: selected control point">
        <div><label for="${id}-value">Value</label>
          <input type="number" id="${id}-value" min="0" max="1" step="0.01"></div>
        <div><label for="${id}-opacity">Opacity</label>
          <input type="number" id="${id}-opacity" min="0" max="1" step="0.005"></div>
        <div><label for="${id}-colour">Colour</label>
          <input type="color" id="${id}-colour"></div>
      </div>
      <div class="button-row">
        <button type="button" data-action="previous">Previous point</button>
        <button type="button" data-action="next">Next point</button>
        <button type="button" data-action="add">Add point</button>
        <button type="button" data-action="delete">Delete point</button>
      </div>`;
    this.container = container;
    this.presetSelect = container.querySelector(`#${id}-preset`);
    this.canvas = container.querySelector("canvas");
    this.context = this.canvas.getContext("2d");
    this.valueInput = container.querySelector(`#${id}-value`);
    this.opacityInput = container.querySelector(`#${id}-opacity`);
    this.colourInput = container.querySelector(`#${id}-colour`);

    this.presetSelect.addEventListener("change", () => {
      this.choosePreset(this.presetSelect.value);
      this.onPresetChosen?.(this.presetName);
    });
    this.canvas.addEventListener("pointerdown", (e) => this.onPointerDown(e));
    this.canvas.addEventListener("pointermove", (e) => this.onPointerMove(e));
    this.canvas.addEventListener("pointerup", (e) => this.onPointerUp(e));
    this.canvas.addEventListener("pointercancel", (e) => this.onPointerUp(e));
    this.canvas.addEventListener("keydown", (e) => this.onKeyDown(e));
    this.valueInput.addEventListener("input", () => this.editSelected({ value: Number(this.valueInput.value) }));
    this.opacityInput.addEventListener("input", () => this.editSelected({ opacity: Number(this.opacityInput.value) }));
    this.colourInput.addEventListener("input", () => this.editSelected({ rgb: fromHex(this.colourInput.value) }));
    container.querySelector(".button-row").addEventListener("click", (e) => {
      const action = e.target.closest("button")?.dataset.action;
      if (action === "previous") this.select(this.selected - 1);
      else if (action === "next") this.select(this.selected + 1);
      else if (action === "add") this.addBetween();
      else if (action === "delete") this.deleteSelected();
    });
    new ResizeObserver(() => this.draw()).observe(this.canvas);
    this.syncControls();
  }

  get isEditing() {
    return this.dragging !== null;
  }

  setEnabled(enabled) {
    this.enabled = enabled;
    for (const element of this.container.querySelectorAll("input, select, button")) element.disabled = !enabled;
    this.canvas.tabIndex = enabled ? 0 : -1;
    this.canvas.style.opacity = enabled ? "" : "0.5";
  }

  setHistogram(counts) {
    this.histogram = counts ?? null;
    this.draw();
  }

  // The luggage palette of the volume shown ({points}), or null when it has no calibration: listed as a preset.
  setScanPreset(transferFunction) {
    this.scanPoints = transferFunction?.points ? copyPoints(transferFunction.points) : null;
    const option = this.presetSelect.querySelector(`option[value="${SCAN_PRESET}"]`);
    option.hidden = option.disabled = !this.scanPoints;
    const named = this.nameOf(this.points);
    if (this.presetName === SCAN_PRESET || named === SCAN_PRESET) this.presetName = named;
    this.syncControls();
  }

  nameOf(points) {
    if (this.scanPoints && samePoints(points, this.scanPoints)) return SCAN_PRESET;
    return presetNameOf(points) ?? "custom";
  }

  // Shows a transfer function from the server's state (ignored while the user drags a point).
  setFunction(transferFunction) {
    if (this.dragging) return;
    this.points = pointsOf(transferFunction);
    this.presetName = transferFunction?.preset ?? this.nameOf(this.points);
    this.selected = clamp(this.selected, 0, this.points.length - 1);
    this.syncControls();
    this.draw();
  }

  get description() {
    // The scan's palette goes as the server wrote it, unrounded, so that the state names it again.
    if (this.presetName === SCAN_PRESET && this.scanPoints) return { points: copyPoints(this.scanPoints) };
    if (this.presetName !== "custom" && this.presetName !== SCAN_PRESET) return { preset: this.presetName };
    return {
      points: this.points.map((p) => ({ value: round(p.value), rgba: p.rgba.map((c) => round(clamp(c, 0, 1))) })),
    };
  }

  choosePreset(name) {
    const points = name === SCAN_PRESET ? (this.scanPoints ? copyPoints(this.scanPoints) : null) : presetPoints(name);
    if (!points) return;
    this.points = points;
    this.presetName = name;
    this.selected = clamp(this.selected, 0, points.length - 1);
    this.changed();
  }

  changed() {
    this.syncControls();
    this.draw();
    this.onChange?.(this.description);
  }

  edited() {
    this.presetName = "custom";
    this.changed();
  }

  select(index) {
    this.selected = clamp(index, 0, this.points.length - 1);
    this.syncControls();
    this.draw();
  }

  // Moves the selected point, keeping the points in order of value.
  editSelected({ value, opacity, rgb }) {
    const point = this.points[this.selected];
    if (!point) return;
    if (value !== undefined && Number.isFinite(value)) point.value = this.clampValue(this.selected, value);
    if (opacity !== undefined && Number.isFinite(opacity)) point.rgba[3] = clamp(opacity, 0, 1);
    if (rgb) point.rgba = [...rgb, point.rgba[3]];
    this.edited();
  }

  clampValue(index, value) {
    const lo = index > 0 ? this.points[index - 1].value + MIN_VALUE_GAP : 0;
    const hi = index < this.points.length - 1 ? this.points[index + 1].value - MIN_VALUE_GAP : 1;
    return clamp(value, Math.max(0, lo), Math.min(1, hi));
  }

  // Inserts a point at `value`; returns its index, or -1 when it would sit on another point.
  insertAt(value, opacity) {
    if (this.points.length >= MAX_POINTS) return -1;
    value = clamp(value, 0, 1);
    if (this.points.some((p) => Math.abs(p.value - value) < MIN_VALUE_GAP)) return -1;
    const rgba = sampleAt(this.points, value);
    rgba[3] = opacity ?? rgba[3];
    let index = this.points.findIndex((p) => p.value > value);
    if (index < 0) index = this.points.length;
    this.points.splice(index, 0, { value, rgba });
    return index;
  }

  addBetween() {
    const a = this.points[this.selected];
    const b = this.points[this.selected + 1] ?? this.points[this.selected - 1];
    const value = b ? (a.value + b.value) / 2 : a.value < 0.5 ? a.value + 0.1 : a.value - 0.1;
    const index = this.insertAt(value);
    if (index >= 0) {
      this.selected = index;
      this.edited();
    }
  }

  deleteSelected() {
    if (this.points.length <= 1) return;
    this.points.splice(this.selected, 1);
    this.selected = clamp(this.selected, 0, this.points.length - 1);
    this.edited();
  }

  syncControls() {
    const point = this.points[this.selected];
    this.presetSelect.value = this.presetName;
    if (!point) return;
    if (document.activeElement !== this.valueInput) this.valueInput.value = point.value.toFixed(3);
    if (document.activeElement !== this.opacityInput) this.opacityInput.value = point.rgba[3].toFixed(3);
    this.colourInput.value = toHex(point.rgba);
  }

  // ---- Pointer and keyboard ----

  canvasPosition(event) {
    const rect = this.canvas.getBoundingClientRect();
    return {
      x: clamp((event.clientX - rect.left) / rect.width, 0, 1),
      y: clamp((event.clientY - rect.top) / rect.height, 0, 1),
      rect,
    };
  }

  pointAt({ x, y, rect }) {
    let best = -1;
    let bestDistance = HIT_RADIUS_PX;
    this.points.forEach((p, i) => {
      const dx = (p.value - x) * rect.width;
      const dy = (opacityToY(p.rgba[3]) - y) * rect.height;
      const d = Math.hypot(dx, dy);
      if (d <= bestDistance) {
        best = i;
        bestDistance = d;
      }
    });
    return best;
  }

  onPointerDown(event) {
    if (!this.enabled || event.button !== 0) return;
    event.preventDefault();
    this.canvas.focus({ preventScroll: true });
    const position = this.canvasPosition(event);
    let index = this.pointAt(position);
    if (index < 0) {
      index = this.insertAt(position.x, yToOpacity(position.y));
      if (index < 0) return;
      this.selected = index;
      this.edited();
    }
    this.selected = index;
    this.dragging = { pointerId: event.pointerId };
    this.canvas.setPointerCapture(event.pointerId);
    this.syncControls();
    this.draw();
  }

  onPointerMove(event) {
    if (!this.dragging || this.dragging.pointerId !== event.pointerId) return;
    const { x, y } = this.canvasPosition(event);
    this.editSelected({ value: x, opacity: yToOpacity(y) });
  }

  onPointerUp(event) {
    if (!this.dragging || this.dragging.pointerId !== event.pointerId) return;
    this.dragging = null;
    if (this.canvas.hasPointerCapture(event.pointerId)) this.canvas.releasePointerCapture(event.pointerId);
  }

  onKeyDown(event) {
    const point = this.points[this.selected];
    if (!point || !this.enabled) return;
    const step = event.shiftKey ? 0.05 : 0.01;
    let handled = true;
    switch (event.key) {
      case "ArrowLeft": this.editSelected({ value: point.value - step }); break;
      case "ArrowRight": this.editSelected({ value: point.value + step }); break;
      case "ArrowUp": this.editSelected({ opacity: yToOpacity(opacityToY(point.rgba[3]) - step) }); break;
      case "ArrowDown": this.editSelected({ opacity: yToOpacity(opacityToY(point.rgba[3]) + step) }); break;
      case "[": this.select(this.selected - 1); break;
      case "]": this.select(this.selected + 1); break;
      case "Delete":
      case "Backspace": this.deleteSelected(); break;
      case "Insert":
      case "+": this.addBetween(); break;
      default: handled = false;
    }
    if (handled) event.preventDefault();
  }

  // ---- Drawing ----

  draw() {
    const canvas = this.canvas;
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(canvas.clientWidth * ratio));
    const height = Math.max(1, Math.round(canvas.clientHeight * ratio));
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
    const g = this.context;
    g.clearRect(0, 0, width, height);
    const stripHeight = 8 * ratio;
    const plotHeight = height - stripHeight;

    if (this.histogram?.length) {
      const counts = this.histogram;
      // The first bin (air) dwarfs the rest; scale by the largest of the others, logarithmically.
      const peak = Math.max(1, ...counts.slice(1));
      const logPeak = Math.log1p(peak);
      g.fillStyle = "rgba(150, 160, 175, 0.35)";
      const binWidth = width / counts.length;
      counts.forEach((count, i) => {
        const h = Math.min(1, Math.log1p(count) / logPeak) * plotHeight;
        g.fillRect(i * binWidth, plotHeight - h, Math.max(1, binWidth - 0.5), h);
      });
    }

    // Colour strip and the opacity curve, sampled as the renderer interpolates.
    const samples = 128;
    for (let i = 0; i < samples; i++) {
      const rgba = sampleAt(this.points, (i + 0.5) / samples);
      g.fillStyle = cssColour(rgba, Math.max(0.15, Math.sqrt(rgba[3])));
      g.fillRect((i / samples) * width, plotHeight, width / samples + 1, stripHeight);
    }
    const xOf = (value) => value * width;
    const yOf = (opacity) => opacityToY(opacity) * plotHeight;
    g.beginPath();
    g.moveTo(0, yOf(sampleAt(this.points, 0)[3]));
    for (const p of this.points) g.lineTo(xOf(p.value), yOf(p.rgba[3]));
    g.lineTo(width, yOf(sampleAt(this.points, 1)[3]));
    g.strokeStyle = "rgba(255, 255, 255, 0.85)";
    g.lineWidth = 1.5 * ratio;
    g.stroke();
    g.lineTo(width, plotHeight);
    g.lineTo(0, plotHeight);
    g.closePath();
    g.fillStyle = "rgba(255, 176, 32, 0.10)";
    g.fill();

    this.points.forEach((p, i) => {
      const x = xOf(p.value);
      const y = yOf(p.rgba[3]);
      g.beginPath();
      g.arc(x, y, (i === this.selected ? 6 : 4.5) * ratio, 0, Math.PI * 2);
      g.fillStyle = cssColour(p.rgba);
      g.fill();
      g.lineWidth = (i === this.selected ? 2.5 : 1.2) * ratio;
      g.strokeStyle = i === this.selected ? "#4db2ff" : "#ffffff";
      g.stroke();
    });
  }
}
