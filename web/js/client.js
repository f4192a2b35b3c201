// The client's controller: the session, its view state and its restoration, and the panels bound to them.
import { listVolumes, renderView, volumeDetails } from "./api.js";
import { CandidateTour } from "./candidate_tour.js";
import { CommandBatcher } from "./command_batcher.js";
import { SessionConnection } from "./connection.js";
import { ScreenerMode } from "./screening.js";
import { parseFrameMessage } from "./frame_header.js";
import { FrameView } from "./frame_view.js";
import { InputBindings } from "./input_bindings.js";
import { LensOverlay } from "./lens_overlay.js";
import { LensPanel } from "./lens_panel.js";
import { LinkQuality, MODES as LINK_QUALITY_MODES } from "./link_quality.js";
import { LiveFigures } from "./live_figures.js";
import { TransferFunctionEditor } from "./transfer_function_editor.js";
import { pointsOf } from "./transfer_function_presets.js";
import { cameraFrame, focusStepBetween, projectToScreen } from "./vec3.js";

const DEFAULT_LENS_RADIUS_PX = 120;
const MIN_LENS_RADIUS_PX = 8;
const RESIZE_SETTLE_MS = 120;
const MESSAGE_MS = 3500;
// How often the link's figures are looked at (they are taken over windows of link_quality.js's WINDOW_MS).
const LINK_CHECK_MS = 250;
const RESTORE_TIMEOUT_MS = 8000;
// "See through inside the lens": the share of the context's opacity kept (bench/RESULTS.md, threat image projection).
const SEE_THROUGH_OPACITY = 0.3;
// Opaque wherever there is material: a pick with it stops at the first thing on the ray.
const PICK_ANY_MATERIAL = [
  { value: 0, rgba: [0, 0, 0, 0] },
  { value: 0.02, rgba: [1, 1, 1, 1] },
  { value: 1, rgba: [1, 1, 1, 1] },
];

const byId = (id) => document.getElementById(id);
const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));
const sameJson = (a, b) => JSON.stringify(a) === JSON.stringify(b);

function formatBytes(bytes) {
  if (bytes >= 1 << 30) return `${(bytes / (1 << 30)).toFixed(2)} GiB`;
  if (bytes >= 1 << 20) return `${(bytes / (1 << 20)).toFixed(1)} MiB`;
  return `${(bytes / 1024).toFixed(1)} KiB`;
}

export class UnveilClient {
  // options: { onSignInEnded(reason), onConnectionLost() }: the session was closed because its sign-in ended (a
  // revoked token, a login signed out or expired: the server's close reason), or for any other reason (main.js asks
  // whether the sign-in still holds).
  constructor(options = {}) {
    this.options = options;
    this.stage = byId("stage");
    this.hello = null;
    this.state = null; // the newest state message
    this.savedState = null; // the view to restore after a reconnection
    this.volumes = [];
    this.volumeId = new URLSearchParams(location.search).get("volume");
    this.sessionSize = this.measureStage();
    this.restore = null; // { untilId, selectId, saved, timer } while a reconnection restores the view
    this.lens = null; // the outline shown: { centerPx, radiusPx, mode }
    this.messageTimer = 0;
    this.resizeTimer = 0;
    this.pendingSelectId = 0;
    this.framelessIds = new Set(); // commands answered by a reply of their own, never by a frame (sendWithoutFrame)
    // Frames whose last command is older than this show a volume no longer on screen (screener mode: the bag before,
    // or none while the queue is empty); 0 takes every frame.
    this.shownFromId = 0;

    const wsUrl = `${location.protocol === "https:" ? "wss:" : "ws:"}//${location.host}/api/v1/session`;
    this.connection = new SessionConnection(wsUrl, {
      onStatus: (status, detail) => this.showConnection(status, detail),
      onMessage: (message) => this.onMessage(message),
      onFrame: (buffer) => {
        this.noteFrame(buffer);
        this.frameView.submit(buffer);
      },
      onClose: () => this.onConnectionLost(),
      onSignInEnded: (reason) => this.options.onSignInEnded?.(reason),
    });
    this.batcher = new CommandBatcher(this.connection, {
      onSent: (type, fields, id) => this.onCommandSent(type, fields, id),
    });
    this.figures = new LiveFigures();
    this.linkQuality = new LinkQuality({ onPreset: (preset) => this.batcher.send("quality", { preset }) });
    setInterval(() => this.checkLink(), LINK_CHECK_MS);
    this.frameView = new FrameView(byId("frame"), {
      onDrawn: (header) => this.onFrameDrawn(header),
      onBadFrame: (error) => console.warn("unveil: frame not shown:", error),
      // While a reconnection restores the view, the in-between frames would show the default view: skip them.
      accept: (header) => (!this.restore || header.lastCommandId >= this.restore.untilId) &&
        header.lastCommandId >= this.shownFromId,
    });
    this.overlay = new LensOverlay(byId("lens-overlay"));
    this.bindings = new InputBindings(this.stage, this.viewActions());
    this.lensPanel = new LensPanel(this.lensActions());
    this.setupTransferFunctions();
    this.setupRendering();
    this.setupVolumePicker();
    this.setupToolbar();
    new ResizeObserver(() => this.onStageResized()).observe(this.stage);
    this.screener = new URLSearchParams(location.search).get("mode") === "screener" ? new ScreenerMode(this) : null;
    this.tour = new CandidateTour(this); // the candidates of whatever volume is open (candidate_tour.js)
    this.connection.connect();
  }

  // ---- Session messages ----

  onMessage(message) {
    if (this.tour.onMessage(message)) return;
    if (this.screener?.onMessage(message)) return;
    switch (message.type) {
      case "hello":
        this.onHello(message);
        break;
      case "state":
        this.onState(message);
        break;
      case "picked":
        this.onPicked(message);
        break;
      case "stats":
        this.figures.stats(message);
        break;
      case "error":
        this.onError(message);
        break;
      default:
        console.warn("unveil: unknown reply", message);
    }
  }

  onHello(hello) {
    this.hello = hello;
    this.sendSessionQuality();
    if (this.screener) {
      // The screener's view shows the bag the queue hands out, nothing else.
      this.refreshVolumeList();
      this.sessionSize = this.measureStage();
      this.batcher.clear();
      this.flash("");
      this.screener.onHello();
      return;
    }
    const available = hello.volumes ?? [];
    if (available.length === 0) {
      this.flash("The server has no volumes to show.", 0);
      return;
    }
    if (!this.volumeId || !available.includes(this.volumeId)) this.volumeId = available[0];
    this.refreshVolumeList();
    this.sessionSize = this.measureStage();
    this.batcher.clear();
    this.batcher.send("open", { volume: this.volumeId, ...this.sessionSize });
    this.tour.volumeOpened(this.volumeId);
    const saved = this.savedState;
    if (saved && saved.volume === this.volumeId) {
      this.flash("Reconnected; restoring the view…", 0);
      this.restoreView(saved);
    } else {
      this.flash("");
    }
  }

  onState(state) {
    if (state.id < this.shownFromId) return; // a volume no longer on screen
    this.state = state;
    if (this.restore) {
      if (state.id < this.restore.untilId) return;
      this.endRestore();
      return;
    }
    this.savedState = state;
    this.sessionSize = { width: state.view.width, height: state.view.height };
    this.overlay.setViewSize(state.view.width, state.view.height);
    this.updateLensFromState(state);
    this.lensPanel.show(state.view.lens ?? null, state.view, state.lens.fovAuto, state.lens.path ?? null);
    this.showTransferFunctions(state);
    this.showRendering(state);
    this.stage.dataset.lens = state.view.lens ? "open" : "none";
    this.screener?.drawMarks();
    this.tour.draw();
  }

  // A command whose answer is a reply of its own and no frame (the candidate tour's list and outcomes): sent now,
  // and left out of what the inspection's lastCommandId counts, since no frame will ever show it.
  sendWithoutFrame(type, fields = {}) {
    const id = this.connection.send(type, fields);
    if (id !== null) this.framelessIds.add(id);
    return id;
  }

  // Screener mode: the session shows the bag's volume (again after a reconnection), with the transfer function the
  // screener chose for the bags before; the panels follow it.
  openBagVolume(id) {
    this.volumeId = id;
    this.savedState = null;
    this.lens = null;
    this.drawLens();
    this.batcher.clear();
    this.shownFromId = this.batcher.send("open", { volume: id, ...this.sessionSize }) ?? 0;
    this.tour.volumeOpened(id);
    const kept = this.screener?.keptTransferFunction();
    if (kept) this.batcher.send("transferFunction", kept);
    this.refreshVolumeList();
  }

  // Screener mode without a bag: nothing on screen until the next one opens (its frames only).
  clearView() {
    this.shownFromId = Number.MAX_SAFE_INTEGER;
    this.volumeId = null;
    this.state = null;
    this.savedState = null;
    this.lens = null;
    this.drawLens();
    this.frameView.clear();
    this.tour.volumeOpened(null);
    this.stage.dataset.frames = "no";
    this.stage.dataset.lens = "none";
    this.volumeSelect.value = "";
    byId("volume-details").textContent = "—";
    this.contextEditor.setScanPreset(null);
    this.focusEditor.setScanPreset(null);
  }

  // Screener mode: the server refused to open another volume while a bag is held (bag_held); the view, the picker
  // and the lens outline go back to the bag, which stayed on screen.
  keepBagVolume(id) {
    this.volumeId = id;
    if (this.tour.volume !== id) this.tour.volumeOpened(id);
    this.volumeSelect.value = id;
    const url = new URL(location.href);
    if (url.searchParams.has("volume")) {
      url.searchParams.delete("volume");
      history.replaceState(null, "", url);
    }
    if (this.state) {
      this.savedState = this.state;
      this.onState(this.state);
    }
    this.showVolumeDetails();
  }

  // Opens the lens on a world point (mm) that need not be the first surface under its pixel (a threat behind
  // items): a pick at its projection, then a focus step from the picked point to it. False when it is off screen.
  openLensOnPoint(pointMm) {
    const state = this.state;
    if (!state || !this.connection.isOpen) return false;
    const { width, height } = state.view;
    const px = projectToScreen(cameraFrame(state.view.camera, width, height), pointMm);
    if (!px || px[0] < 0 || px[1] < 0 || px[0] >= width || px[1] >= height) return false;
    const sx = this.sessionSize.width / width;
    const sy = this.sessionSize.height / height;
    this.selectLens([px[0] * sx, px[1] * sy]);
    this.lensOnPoint = { selectId: this.pendingSelectId, pointMm, camera: state.view.camera };
    return true;
  }

  onPicked(picked) {
    if (this.restore && picked.id === this.restore.selectId) {
      this.restoreLensSettings(picked);
      return;
    }
    if (this.lensOnPoint && picked.id === this.lensOnPoint.selectId) {
      const { pointMm, camera } = this.lensOnPoint;
      this.lensOnPoint = null;
      if (picked.hit) {
        const step = focusStepBetween(camera, this.sessionSize.width, this.sessionSize.height, picked.point, pointMm);
        if (step) this.batcher.send("lens.focus", step);
      }
    }
    if (picked.id === this.pendingSelectId) this.pendingSelectId = 0;
    if (!picked.hit) {
      this.lens = this.state?.view.lens ? this.lensFromState(this.state) : null;
      this.drawLens();
      this.flash("Nothing to focus on there: the ray meets no material.");
      return;
    }
    this.lens = { centerPx: picked.lens.centerPx, radiusPx: picked.lens.radiusPx, mode: "open" };
    this.drawLens();
    if (this.focusTfEnabled.checked) this.sendFocusTransferFunction();
  }

  onError(message) {
    const { code, message: text } = message.error ?? {};
    console.warn("unveil: session error", message);
    // A restoring command that failed leaves no state to wait for.
    if (this.restore && (message.id === null || message.id >= this.restore.untilId)) this.endRestore();
    if (code === "volume_removed") {
      this.savedState = null;
      this.refreshVolumeList();
    }
    if (code === "no_lens") return; // a lens binding used while the lens was closing: nothing to tell
    this.flash(text ? `Server: ${text}` : `Server error ${code}`);
  }

  onConnectionLost() {
    this.batcher.clear();
    this.pendingSelectId = 0;
    if (this.restore) clearTimeout(this.restore.timer);
    this.restore = null;
    this.stage.dataset.connected = "false";
    this.options.onConnectionLost?.();
  }

  // The sign-in has ended (PROTOCOL.md 4.10): no reconnection, nothing more sent, and the toolbar says so.
  signedOut() {
    this.connection.stop();
    this.batcher.clear();
    this.showConnection("signed-out", "signed out");
    this.flash("Signed out.", 0);
  }

  onCommandSent(type, fields, id) {
    if (this.restore) this.restore.untilId = Math.max(this.restore.untilId, id);
    if (type !== "quality") this.linkQuality.commandSent();
  }

  showConnection(status, detail) {
    const element = byId("connection-status");
    element.dataset.state = status;
    element.textContent = status === "open" ? "Connected" : status === "connecting" ? "Connecting…" :
      status === "signed-out" ? "Signed out" : `Reconnecting: ${detail}`;
    element.title = element.textContent;
    this.stage.dataset.connected = status === "open" ? "true" : "false";
    if (status === "connecting") this.flash("Connecting to the server…", 0);
    else if (status === "reconnecting") this.flash("Connection lost: reconnecting…", 0);
  }

  // ---- Restoring the view after a reconnection ----

  // The new session starts from the volume's default view: set everything the old one had, in order.
  restoreView(saved) {
    const view = saved.view;
    this.restore = { untilId: 0, selectId: 0, saved, timer: setTimeout(() => this.endRestore(), RESTORE_TIMEOUT_MS) };
    const { eye, center, up, fovYDegrees } = view.camera;
    this.batcher.send("camera", { eye, center, up, fovYDegrees });
    this.batcher.send("shading", view.shading);
    if (view.lens) {
      // No command sets a lens outright, and the old target need not be pickable where it shows. So pick with a
      // transfer function that stops at any material on the ray, then move the focal point to the old target
      // and put the real transfer function back (restoreLensSettings).
      this.batcher.send("transferFunction", { points: PICK_ANY_MATERIAL });
      const sx = this.sessionSize.width / view.width;
      const sy = this.sessionSize.height / view.height;
      const px = [view.lens.centerPx[0] * sx, view.lens.centerPx[1] * sy];
      this.restore.selectId = this.batcher.send("lens.select", { px });
    } else {
      this.batcher.send("transferFunction", view.transferFunction);
    }
  }

  restoreLensSettings(picked) {
    const { saved } = this.restore;
    const lens = saved.view.lens;
    this.batcher.send("transferFunction", saved.view.transferFunction);
    this.batcher.send("lens.radius", { radiusPx: lens.radiusPx });
    this.batcher.send("lens.attraction", { value: lens.attraction });
    this.batcher.send("lens.fov", { degrees: saved.lens.fovAuto ? "auto" : lens.fovDegrees });
    if (lens.yawDegrees || lens.pitchDegrees) {
      this.batcher.send("lens.rotate", { dYawDegrees: lens.yawDegrees, dPitchDegrees: lens.pitchDegrees });
    }
    if (lens.target && picked.hit) {
      const step = focusStepBetween(saved.view.camera, this.sessionSize.width, this.sessionSize.height,
                                    picked.point, lens.target);
      if (step && (Math.abs(step.dxPx) > 0.01 || Math.abs(step.dyPx) > 0.01 || Math.abs(step.dDepthMm) > 0.01)) {
        this.batcher.send("lens.focus", step);
      }
    }
    if (Array.isArray(lens.path)) this.batcher.send("lens.path", { waypoints: lens.path });
    if (lens.focusTransferFunction) {
      this.batcher.send("lens.focusTransferFunction", { transferFunction: lens.focusTransferFunction });
    }
  }

  // Called when the restoring commands are all answered (or have taken too long): the newest state counts again.
  endRestore() {
    if (!this.restore) return;
    clearTimeout(this.restore.timer);
    const hadLens = Boolean(this.restore.saved.view.lens);
    this.restore = null;
    if (this.state) this.onState(this.state);
    this.flash(hadLens && !this.state?.view.lens ? "Reconnected; the lens could not be restored." :
      "Reconnected; view restored.");
  }

  // ---- Frames and the link ----

  // A new session starts at the server's defaults ("full"): it gets the preset in use, or the sliders' settings.
  sendSessionQuality() {
    if (this.linkQuality.mode === "custom") {
      this.batcher.send("quality", this.qualityFromSliders());
    } else if (this.linkQuality.preset !== "full") {
      this.batcher.send("quality", { preset: this.linkQuality.preset });
    }
  }

  // Every frame message as it arrives, drawn or not: what the link carries.
  noteFrame(buffer) {
    let header;
    try {
      header = parseFrameMessage(buffer);
    } catch {
      return; // the frame view reports it
    }
    this.linkQuality.frameReceived(header, buffer.byteLength);
  }

  checkLink() {
    this.linkQuality.tick();
    const last = this.linkQuality.last;
    if (!last || last === this.shownLink) return;
    this.shownLink = last;
    byId("figure-link").textContent = `${(last.bitsPerSecond / 1e6).toFixed(2)} Mbit/s, ` +
      `${last.fps.toFixed(1)} of ${last.expectedFps.toFixed(1)} frames/s` + (last.limited ? " (the link limits)" : "");
  }

  onFrameDrawn(header) {
    const latency = this.connection.latencyUpTo(header.lastCommandId);
    this.figures.frameDrawn(header, latency, this.frameView.framesSkipped);
    this.overlay.setViewSize(header.viewWidth, header.viewHeight);
    if (this.stage.dataset.frames !== "yes") {
      this.stage.dataset.frames = "yes";
      if (this.connection.isOpen && !this.restore) this.flash("");
    }
  }

  // ---- The lens outline: { centerPx, radiusPx, mode: "open" | "pending" (picking) }, or null ----

  lensFromState(state) {
    const lens = state.view.lens;
    return { centerPx: lens.centerPx, radiusPx: lens.radiusPx, mode: "open" };
  }

  // The server's clamp, as its last state gave it; before the first state only the smallest radius is known.
  lensRadiusRange() {
    return this.state?.lens?.radiusRangePx ?? [MIN_LENS_RADIUS_PX, Infinity];
  }

  // The server's lens, except where a local change is newer than the state (so the outline never jumps back).
  updateLensFromState(state) {
    const lens = state.view.lens;
    if (!lens) {
      if (this.pendingSelectId > state.id) return;
      this.lens = null;
    } else {
      const radiusPending = this.batcher.hasPending("lens.radius") || this.connection.lastIdOf("lens.radius") > state.id;
      const radiusPx = radiusPending && this.lens ? this.lens.radiusPx : lens.radiusPx;
      if (this.pendingSelectId > state.id) return;
      if (this.connection.lastIdOf("lens.close") > state.id) return;
      this.lens = { centerPx: lens.centerPx, radiusPx, mode: "open" };
    }
    this.drawLens();
  }

  drawLens() {
    this.overlay.show(this.lens);
  }

  isInsideLens([x, y]) {
    const lens = this.lens;
    if (!lens) return false;
    return Math.hypot(x - lens.centerPx[0], y - lens.centerPx[1]) < lens.radiusPx;
  }

  // ---- Actions of the bindings and panels ----

  selectLens(px) {
    if (!this.connection.isOpen) return;
    const radiusPx = clamp(this.lens?.radiusPx ?? this.state?.view.lens?.radiusPx ?? DEFAULT_LENS_RADIUS_PX,
                           ...this.lensRadiusRange());
    this.lens = { centerPx: px, radiusPx, mode: "pending" };
    this.drawLens();
    this.pendingSelectId = this.batcher.send("lens.select", { px }) ?? 0;
  }

  closeLens() {
    if (!this.lens && !this.state?.view.lens) return;
    this.lens = null;
    this.drawLens();
    this.batcher.send("lens.close");
  }

  changeRadius(deltaPx) {
    if (!this.lens) return;
    this.lens.radiusPx = clamp(this.lens.radiusPx + deltaPx, ...this.lensRadiusRange());
    this.drawLens();
    this.batcher.add("lens.radius", { deltaPx });
  }

  setRadius(radiusPx) {
    if (!this.lens) return;
    this.lens.radiusPx = clamp(radiusPx, ...this.lensRadiusRange());
    this.drawLens();
    this.batcher.add("lens.radius", { radiusPx: this.lens.radiusPx });
  }

  hasLens() {
    return Boolean(this.lens && this.lens.mode === "open") || Boolean(this.state?.view.lens);
  }

  viewActions() {
    return {
      toSessionPx: (clientX, clientY) => {
        const rect = this.stage.getBoundingClientRect();
        // Whole pointer coordinates name a pixel; the server's coordinates put its centre at +0.5.
        const centre = (v) => (Number.isInteger(v) ? v + 0.5 : v);
        return [
          ((centre(clientX) - rect.left) / rect.width) * this.sessionSize.width,
          ((centre(clientY) - rect.top) / rect.height) * this.sessionSize.height,
        ];
      },
      pixelScale: () => this.sessionSize.width / Math.max(1, this.stage.clientWidth),
      isInsideLens: (px) => this.isInsideLens(px),
      orbit: (dYaw, dPitch) => this.batcher.add("camera.orbit", { orbit: [dYaw, dPitch] }),
      pan: (dx, dy) => this.batcher.add("camera.pan", { pan: [dx, dy] }),
      zoom: (factor) => this.batcher.add("camera.zoom", { zoom: clamp(factor, 0.01, 100) }),
      changeRadius: (delta) => this.changeRadius(delta),
      changeAttraction: (delta) => this.hasLens() && this.batcher.add("lens.attraction", { delta }),
      changeFov: (delta) => this.hasLens() && this.batcher.add("lens.fov", { delta }),
      rotateLens: (dYaw, dPitch) =>
        this.hasLens() && this.batcher.add("lens.rotate", { dYawDegrees: dYaw, dPitchDegrees: dPitch }),
      moveFocalPoint: (dx, dy, dDepth) =>
        this.hasLens() && this.batcher.add("lens.focus", { dxPx: dx, dyPx: dy, dDepthMm: dDepth }),
      selectLens: (px) => this.selectLens(px),
      // Shift + double-click in screener mode: a mark instead of a lens.
      placeMark: (px) => {
        if (!this.screener) return false;
        this.screener.placeMark(px);
        return true;
      },
      closeLens: () => this.closeLens(),
      toggleHelp: () => this.toggleHelp(),
      isHelpOpen: () => byId("help-dialog").open,
    };
  }

  lensActions() {
    return {
      openAtCentre: () => this.selectLens([this.sessionSize.width / 2, this.sessionSize.height / 2]),
      close: () => this.closeLens(),
      setRadius: (px) => this.setRadius(px),
      setAttraction: (value) => this.hasLens() && this.batcher.add("lens.attraction", { value }),
      setFov: (degrees) => {
        if (!this.hasLens()) return;
        if (degrees === "auto") this.batcher.send("lens.fov", { degrees });
        else this.batcher.add("lens.fov", { degrees: clamp(degrees, 1, 180) });
      },
      rotateBy: (dYaw, dPitch) =>
        this.hasLens() && this.batcher.add("lens.rotate", { dYawDegrees: dYaw, dPitchDegrees: dPitch }),
      moveFocalPoint: (dx, dy, dDepth) =>
        this.hasLens() && this.batcher.add("lens.focus", { dxPx: dx, dyPx: dy, dDepthMm: dDepth }),
    };
  }

  // ---- Size ----

  measureStage() {
    const maxWidth = this.hello?.limits?.maxWidth ?? 7680;
    const maxHeight = this.hello?.limits?.maxHeight ?? 4320;
    return {
      width: clamp(Math.round(this.stage.clientWidth), 16, maxWidth),
      height: clamp(Math.round(this.stage.clientHeight), 16, maxHeight),
    };
  }

  onStageResized() {
    clearTimeout(this.resizeTimer);
    this.resizeTimer = setTimeout(() => {
      const size = this.measureStage();
      if (!this.state || sameJson(size, this.sessionSize)) return;
      if (this.lens) {
        const sx = size.width / this.sessionSize.width;
        const sy = size.height / this.sessionSize.height;
        this.lens = { ...this.lens, centerPx: [this.lens.centerPx[0] * sx, this.lens.centerPx[1] * sy] };
      }
      this.sessionSize = size;
      this.batcher.add("resize", size);
    }, RESIZE_SETTLE_MS);
  }

  // ---- Transfer functions ----

  setupTransferFunctions() {
    this.contextEditor = new TransferFunctionEditor(byId("tf-panel-context"), {
      name: "Context transfer function",
      onChange: (tf) => this.batcher.add("transferFunction", tf),
      onPresetChosen: (name) => this.screener?.presetChosen(name),
    });
    this.focusEditor = new TransferFunctionEditor(byId("focus-tf-editor"), {
      name: "Transfer function inside the lens",
      onChange: () => this.sendFocusTransferFunction(),
    });
    this.focusTfEnabled = byId("focus-tf-enabled");
    this.focusEditor.setEnabled(false);
    this.focusTfEnabled.addEventListener("change", () => {
      const on = this.focusTfEnabled.checked;
      this.focusEditor.setEnabled(on);
      if (on) this.focusEditor.setFunction(this.contextEditor.description);
      this.showFocusNote();
      if (on) this.sendFocusTransferFunction();
      else if (this.hasLens()) this.batcher.send("lens.focusTransferFunction", {});
    });
    byId("focus-tf-see-through").addEventListener("click", () => {
      // The context's colours at a fraction of their opacity: same-density items touching in depth stay apart.
      const points = pointsOf(this.contextEditor.description).map((p) => ({
        value: p.value, rgba: [p.rgba[0], p.rgba[1], p.rgba[2], p.rgba[3] * SEE_THROUGH_OPACITY],
      }));
      this.focusTfEnabled.checked = true;
      this.focusEditor.setEnabled(true);
      this.focusEditor.setFunction({ points });
      this.sendFocusTransferFunction();
    });
    const tabs = [byId("tf-tab-context"), byId("tf-tab-focus")];
    const selectTab = (tab) => {
      for (const t of tabs) {
        const selected = t === tab;
        t.setAttribute("aria-selected", String(selected));
        t.tabIndex = selected ? 0 : -1;
        byId(t.getAttribute("aria-controls")).hidden = !selected;
      }
      // A hidden canvas has no size; draw once it shows.
      (tab === tabs[0] ? this.contextEditor : this.focusEditor).draw();
    };
    tabs.forEach((tab, i) => {
      tab.addEventListener("click", () => selectTab(tab));
      tab.addEventListener("keydown", (e) => {
        if (e.key !== "ArrowLeft" && e.key !== "ArrowRight") return;
        e.preventDefault();
        const next = tabs[(i + (e.key === "ArrowRight" ? 1 : tabs.length - 1)) % tabs.length];
        next.focus();
        selectTab(next);
      });
    });
  }

  sendFocusTransferFunction() {
    if (!this.focusTfEnabled.checked) return;
    this.showFocusNote();
    if (this.hasLens()) {
      this.batcher.add("lens.focusTransferFunction", { transferFunction: this.focusEditor.description });
    }
  }

  showFocusNote() {
    byId("focus-tf-note").textContent = !this.focusTfEnabled.checked
      ? "Off: the lens shows the context transfer function."
      : this.hasLens() ? "Applied inside the open lens." : "Applies as soon as a lens opens.";
  }

  showTransferFunctions(state) {
    const tfPending = this.batcher.hasPending("transferFunction") || this.connection.lastIdOf("transferFunction") > state.id;
    if (!tfPending && !this.contextEditor.isEditing) this.contextEditor.setFunction(state.view.transferFunction);
    const focus = state.view.lens?.focusTransferFunction;
    const focusPending = this.batcher.hasPending("lens.focusTransferFunction") ||
      this.connection.lastIdOf("lens.focusTransferFunction") > state.id;
    if (focus && !focusPending && !this.focusEditor.isEditing) {
      this.focusTfEnabled.checked = true;
      this.focusEditor.setEnabled(true);
      this.focusEditor.setFunction(focus);
    }
    this.showFocusNote();
  }

  // ---- Shading and quality ----

  setupRendering() {
    this.shadingToggle = byId("shading-enabled");
    this.shadingToggle.addEventListener("change", () => {
      const shading = { ...(this.state?.view.shading ?? {}), enabled: this.shadingToggle.checked };
      this.batcher.send("shading", shading);
    });
    this.linkSelect = byId("link-quality");
    this.linkSelect.addEventListener("change", () => {
      if (LINK_QUALITY_MODES.includes(this.linkSelect.value)) this.linkQuality.setMode(this.linkSelect.value);
    });
    this.qualitySliders = {
      interactive: byId("quality-interactive"),
      scale: byId("quality-scale"),
      still: byId("quality-still"),
    };
    for (const [name, slider] of Object.entries(this.qualitySliders)) {
      slider.addEventListener("input", () => {
        byId(`${slider.id}-value`).value = name === "scale" ? Number(slider.value).toFixed(2) : slider.value;
        // The sliders' settings are the user's: no preset replaces them until one is chosen again.
        this.linkSelect.value = "custom";
        this.linkQuality.setMode("custom");
        this.batcher.add("quality", this.qualityFromSliders());
      });
    }
  }

  qualityFromSliders() {
    const s = this.qualitySliders;
    return {
      interactive: { jpegQuality: Number(s.interactive.value), scale: Number(s.scale.value) },
      still: { jpegQuality: Number(s.still.value) },
    };
  }

  showRendering(state) {
    if (this.connection.lastIdOf("shading") <= state.id) this.shadingToggle.checked = state.view.shading.enabled;
    if (this.batcher.hasPending("quality") || this.connection.lastIdOf("quality") > state.id) return;
    const q = state.quality;
    byId("link-quality-note").textContent = `In use: ${q.preset === "slow-link" ? "slow link" : q.preset}` +
      (this.linkQuality.mode === "auto" ? " (chosen by the measured link)" : "");
    const set = (name, value, text) => {
      if (document.activeElement === this.qualitySliders[name]) return;
      this.qualitySliders[name].value = String(value);
      byId(`${this.qualitySliders[name].id}-value`).value = text;
    };
    set("interactive", q.interactive.jpegQuality, String(q.interactive.jpegQuality));
    set("scale", q.interactive.scale, q.interactive.scale.toFixed(2));
    set("still", q.still.jpegQuality, String(q.still.jpegQuality));
  }

  // ---- Volumes ----

  setupVolumePicker() {
    this.volumeSelect = byId("volume-select");
    this.volumeSelect.addEventListener("change", () => this.switchVolume(this.volumeSelect.value));
  }

  async refreshVolumeList() {
    try {
      this.volumes = await listVolumes();
    } catch (error) {
      this.flash(`Could not list the volumes: ${error.message}`);
      return;
    }
    const select = this.volumeSelect;
    select.replaceChildren(
      ...this.volumes.map((v) => {
        const option = document.createElement("option");
        option.value = v.id;
        option.textContent = `${v.name ?? v.id} — ${v.dims.join("×")}, ${formatBytes(v.memoryBytes)}`;
        return option;
      }),
    );
    if (this.volumeId) select.value = this.volumeId;
    this.showVolumeDetails();
  }

  async showVolumeDetails() {
    const id = this.volumeId;
    const summary = this.volumes.find((v) => v.id === id);
    const details = byId("volume-details");
    if (!summary) {
      details.textContent = "—";
      return;
    }
    details.textContent = `${summary.dims.join(" × ")} voxels, ${summary.dtype}, ${formatBytes(summary.memoryBytes)}` +
      (summary.format ? `, ${summary.format}` : "");
    try {
      const full = await volumeDetails(id);
      if (id !== this.volumeId) return;
      const spacing = full.spacingMm?.map((s) => s.toFixed(2)).join(" × ");
      if (spacing) details.textContent += `; voxels ${spacing} mm`;
      details.textContent += full.calibration ? `; calibration: ${full.calibration.source}` :
        "; no material calibration (ct-bone preset)";
      details.dataset.calibration = full.calibration?.kind ?? "none";
      this.contextEditor.setScanPreset(full.calibration?.transferFunction ?? null);
      this.focusEditor.setScanPreset(full.calibration?.transferFunction ?? null);
      this.contextEditor.setHistogram(full.histogram?.counts);
      this.focusEditor.setHistogram(full.histogram?.counts);
    } catch (error) {
      console.warn("unveil: volume details", error);
    }
  }

  switchVolume(id) {
    if (!id || id === this.volumeId) return;
    this.volumeId = id;
    this.savedState = null;
    this.lens = null;
    this.drawLens();
    this.batcher.clear();
    this.batcher.send("open", { volume: id, ...this.sessionSize });
    this.tour.volumeOpened(id);
    const url = new URL(location.href);
    url.searchParams.set("volume", id);
    history.replaceState(null, "", url);
    this.showVolumeDetails();
  }

  // ---- Toolbar: screenshot, help, panels ----

  setupToolbar() {
    const help = byId("help-dialog");
    byId("help-button").addEventListener("click", () => this.toggleHelp());
    help.addEventListener("click", (e) => {
      if (e.target === help) help.close(); // a click on the backdrop
    });
    byId("screenshot-button").addEventListener("click", () => this.screenshot());
    const toggle = byId("panels-toggle");
    toggle.addEventListener("click", () => {
      const hidden = document.body.classList.toggle("panels-hidden");
      toggle.setAttribute("aria-expanded", String(!hidden));
    });
  }

  toggleHelp() {
    const help = byId("help-dialog");
    if (help.open) help.close();
    else help.showModal();
  }

  // A full-quality render of the current view (PNG), downloaded as a file.
  async screenshot() {
    const button = byId("screenshot-button");
    if (!this.state) return;
    const { volume, view } = this.state;
    button.disabled = true;
    button.textContent = "Rendering…";
    try {
      const blob = await renderView(volume, view, "png");
      const stamp = new Date().toISOString().replace(/[:.]/g, "-").replace("T", "_").slice(0, 19);
      const link = document.createElement("a");
      link.href = URL.createObjectURL(blob);
      link.download = `unveil-${volume}-${stamp}.png`;
      document.body.append(link);
      link.click();
      link.remove();
      setTimeout(() => URL.revokeObjectURL(link.href), 10000);
      this.flash(`Saved ${link.download} (${view.width}×${view.height}).`);
    } catch (error) {
      this.flash(`Screenshot failed: ${error.message}`);
    } finally {
      button.disabled = false;
      button.textContent = "Screenshot";
    }
  }

  // A short message over the bottom of the view; durationMs 0 keeps it until the next one.
  flash(text, durationMs = MESSAGE_MS) {
    const element = byId("stage-message");
    element.textContent = text;
    clearTimeout(this.messageTimer);
    if (text && durationMs > 0) this.messageTimer = setTimeout(() => (element.textContent = ""), durationMs);
  }

  // What tests and the console may inspect (read-only views of the client's state).
  inspection() {
    const client = this;
    return {
      get state() { return client.state; },
      get hello() { return client.hello; },
      get lens() { return client.lens; },
      get sessionSize() { return client.sessionSize; },
      get connected() { return client.connection.isOpen; },
      get connections() { return client.connection.connections; },
      // The newest command a frame will show.
      get lastCommandId() {
        let id = client.connection.nextId - 1;
        while (client.framelessIds.has(id)) id--;
        return id;
      },
      get restoring() { return client.restore !== null; },
      get framesDrawn() { return client.frameView.framesDrawn; },
      get lastFrame() {
        const h = client.frameView.lastHeader;
        if (!h) return null;
        const { jpeg, ...header } = h;
        return header;
      },
      get screener() { return client.screener?.inspection() ?? null; },
      get tour() { return client.tour.inspection(); },
      get linkQuality() {
        const q = client.linkQuality;
        return { mode: q.mode, preset: q.preset, trying: q.trying, switches: q.switches, judged: q.judged,
                 last: q.last, history: [...q.history], received: { ...q.received } };
      },
      get figures() {
        return { fps: client.figures.framesPerSecond, latencyMs: client.figures.latencyMs };
      },
    };
  }
}
