// Picks the session's quality preset (PROTOCOL.md 5.2) from what the link carries: "slow-link" once the frames
// come much slower than the server renders them while the input moves, "full" again after a successful try.

// The frame rate the client aims at while the input moves.
export const TARGET_FPS = 30;
// The figures are taken over windows of this length.
export const WINDOW_MS = 1000;
// A window is a moving one when at least this many view commands went out in it; others say nothing of the link.
export const MIN_COMMANDS_PER_WINDOW = 5;
// The link limits when the frames arrive at under this share of the rate the server could send them at: the
// target, the commands sent and the server's render and encode time per frame (from the frame headers) each bound
// it. The share leaves room for the server's work that the headers do not count (an unthrottled link on the CPU
// backend gets 0.9 to 1 of that rate) and for a window's count of frames being whole.
export const LIMITED_SHARE = 0.6;
// Moving windows in a row that must be limited before the preset changes (a busy machine's pause of a second or
// two is not a slow link).
export const LIMITED_WINDOWS = 3;
// A window in which tick() came this late once says nothing either: the page itself was held up (a busy client
// machine takes its frames late whatever the link).
export const LATE_TICK_MS = 600;
// Moving windows kept for inspection.
const HISTORY_WINDOWS = 10;
// On slow-link, full is tried again after this long (doubled after each failed try, up to the maximum); a try
// succeeds after this many moving windows without LIMITED_WINDOWS limited ones in a row.
export const FIRST_RETRY_MS = 30000;
export const MAX_RETRY_MS = 240000;
export const TRY_WINDOWS = 3;

export const PRESETS = Object.freeze(["full", "slow-link"]);
// "custom": the sliders' own settings, which no preset replaces.
export const MODES = Object.freeze(["auto", ...PRESETS, "custom"]);

export class LinkQuality {
  // onPreset(name) runs whenever the preset to use changes (in auto mode by the rule, else by the choice).
  constructor({ onPreset, now = () => performance.now() } = {}) {
    this.onPreset = onPreset;
    this.now = now;
    this.mode = "auto";
    this.preset = "full";
    this.trying = false; // full again, on trial
    this.retryMs = FIRST_RETRY_MS;
    this.slowSince = 0;
    this.limitedInRow = 0;
    this.tryWindows = 0;
    this.lastCostMs = null;
    this.last = null; // the last moving window's figures, for the live figures and tests
    this.switches = 0;
    this.judged = 0; // moving windows so far
    this.history = []; // the last moving windows' figures
    this.received = { frames: 0, bytes: 0 }; // every frame so far, for the live figures and tests
    this.lastTickAt = undefined;
    this.startWindow(this.now());
  }

  startWindow(at) {
    this.window = { startedAt: at, frames: 0, bytes: 0, costMs: 0, commands: 0, late: false };
  }

  // "auto", a preset (kept as chosen) or "custom" (nothing sent).
  setMode(mode) {
    if (!MODES.includes(mode)) throw new Error(`unknown link quality mode ${mode}`);
    this.mode = mode;
    this.limitedInRow = 0;
    this.trying = false;
    this.retryMs = FIRST_RETRY_MS;
    this.slowSince = this.now();
    if (mode !== "custom") this.use(mode === "auto" ? this.preset : mode, this.now(), { force: true });
  }

  // A view command went out (it asks for a frame).
  commandSent() {
    this.window.commands++;
  }

  // A frame message arrived: its size on the wire and its header's render and encode time. Still frames count
  // too: a drag slower than the server's still delay gets one between its commands.
  frameReceived(header, messageBytes) {
    this.received.frames++;
    this.received.bytes += messageBytes;
    this.window.frames++;
    this.window.bytes += messageBytes;
    this.window.costMs += header.renderMs + header.encodeMs;
  }

  // Closes the window when it is over; call it several times a window, well within LATE_TICK_MS of each other (a
  // stalled link brings no frames to do it).
  tick() {
    const now = this.now();
    if (this.lastTickAt !== undefined && now - this.lastTickAt > LATE_TICK_MS) this.window.late = true;
    this.lastTickAt = now;
    const elapsedMs = now - this.window.startedAt;
    if (elapsedMs < WINDOW_MS) return;
    const w = this.window;
    this.startWindow(now);
    if (w.frames > 0) this.lastCostMs = w.costMs / w.frames;
    if (w.late || w.commands < MIN_COMMANDS_PER_WINDOW * (elapsedMs / WINDOW_MS)) return;
    const seconds = elapsedMs / 1000;
    const serverFps = this.lastCostMs > 0 ? 1000 / this.lastCostMs : TARGET_FPS;
    const expectedFps = Math.min(TARGET_FPS, w.commands / seconds, serverFps);
    const fps = w.frames / seconds;
    const limited = fps < LIMITED_SHARE * expectedFps;
    this.last = { fps, expectedFps, bitsPerSecond: (8 * w.bytes) / seconds, limited, at: now };
    this.history.push(this.last);
    if (this.history.length > HISTORY_WINDOWS) this.history.shift();
    this.judged++;
    this.limitedInRow = limited ? this.limitedInRow + 1 : 0;
    if (this.mode === "auto") this.decide(now);
  }

  decide(now) {
    if (this.preset === "full") {
      if (this.limitedInRow >= LIMITED_WINDOWS) {
        if (this.trying) this.retryMs = Math.min(MAX_RETRY_MS, this.retryMs * 2);
        this.trying = false;
        this.limitedInRow = 0;
        this.slowSince = now;
        this.use("slow-link", now);
      } else if (this.trying && ++this.tryWindows >= TRY_WINDOWS) {
        this.trying = false;
        this.retryMs = FIRST_RETRY_MS;
      }
    } else if (this.limitedInRow === 0 && now - this.slowSince >= this.retryMs) {
      // Tried while the input moves, so that the next windows judge it.
      this.trying = true;
      this.tryWindows = 0;
      this.use("full", now);
    }
  }

  // `force`: tell even an unchanged preset (a choice in the UI replaces whatever the session had).
  use(preset, now, { force = false } = {}) {
    const changed = preset !== this.preset;
    this.preset = preset;
    if (changed) this.switches++;
    // The frames of the old preset still on their way would count against the new one.
    this.startWindow(now);
    this.limitedInRow = 0;
    if (changed || force) this.onPreset?.(preset);
  }
}
