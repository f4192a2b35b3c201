// Gathers the continuous inputs (drags, wheel, sliders) into at most one command of each kind per interval.
const FLUSH_INTERVAL_MS = 16;

// How two pending commands of one kind combine: steps add up, factors multiply, absolute values replace.
function merge(type, pending, next) {
  switch (type) {
    case "camera.orbit":
      return { orbit: [pending.orbit[0] + next.orbit[0], pending.orbit[1] + next.orbit[1]] };
    case "camera.pan":
      return { pan: [pending.pan[0] + next.pan[0], pending.pan[1] + next.pan[1]] };
    case "camera.zoom":
      return { zoom: Math.min(100, Math.max(0.01, pending.zoom * next.zoom)) };
    case "lens.radius":
      if ("deltaPx" in next && "radiusPx" in pending) return { radiusPx: pending.radiusPx + next.deltaPx };
      if ("deltaPx" in next) return { deltaPx: pending.deltaPx + next.deltaPx };
      return next;
    case "lens.attraction":
      if ("delta" in next && "value" in pending) return { value: Math.min(1, Math.max(0, pending.value + next.delta)) };
      if ("delta" in next) return { delta: pending.delta + next.delta };
      return next;
    case "lens.fov":
      if ("delta" in next && typeof pending.degrees === "number") return { degrees: pending.degrees + next.delta };
      if ("delta" in next && "delta" in pending) return { delta: pending.delta + next.delta };
      return next;
    case "lens.rotate":
      return {
        dYawDegrees: (pending.dYawDegrees ?? 0) + (next.dYawDegrees ?? 0),
        dPitchDegrees: (pending.dPitchDegrees ?? 0) + (next.dPitchDegrees ?? 0),
      };
    case "lens.focus":
      return {
        dxPx: (pending.dxPx ?? 0) + (next.dxPx ?? 0),
        dyPx: (pending.dyPx ?? 0) + (next.dyPx ?? 0),
        dDepthMm: (pending.dDepthMm ?? 0) + (next.dDepthMm ?? 0),
      };
    default:
      return next; // transfer functions, shading, resize, quality: the newest replaces
  }
}

// The wire type of a pending kind ("camera.orbit" is a "camera" command).
const wireType = (kind) => (kind.startsWith("camera.") ? "camera" : kind);

export class CommandBatcher {
  constructor(connection, { onSent } = {}) {
    this.connection = connection;
    this.onSent = onSent;
    this.pending = new Map();
    this.timer = 0;
    this.lastFlushAt = 0;
  }

  // Adds a continuous input; it goes out with the next flush, merged with others of its kind.
  add(kind, fields) {
    const pending = this.pending.get(kind);
    this.pending.set(kind, pending ? merge(kind, pending, fields) : fields);
    this.schedule();
  }

  // Sends a one-off command now, after whatever is pending (order is kept). Returns its id.
  send(type, fields = {}) {
    this.flush();
    const id = this.connection.send(type, fields);
    if (id !== null) this.onSent?.(type, fields, id);
    return id;
  }

  hasPending(kind) {
    return this.pending.has(kind);
  }

  clear() {
    this.pending.clear();
    clearTimeout(this.timer);
    this.timer = 0;
  }

  schedule() {
    if (this.timer) return;
    const wait = Math.max(0, FLUSH_INTERVAL_MS - (performance.now() - this.lastFlushAt));
    this.timer = setTimeout(() => {
      this.timer = 0;
      // While commands still wait for the pace, keep merging instead of queueing more.
      if (this.connection.hasBacklog()) {
        this.schedule();
        return;
      }
      this.flush();
    }, wait);
  }

  flush() {
    clearTimeout(this.timer);
    this.timer = 0;
    this.lastFlushAt = performance.now();
    const batch = [...this.pending];
    this.pending.clear();
    for (const [kind, fields] of batch) {
      if (isNoOp(kind, fields)) continue;
      const type = wireType(kind);
      const id = this.connection.send(type, fields);
      if (id !== null) this.onSent?.(type, fields, id);
    }
  }
}

function isNoOp(kind, f) {
  switch (kind) {
    case "camera.orbit":
      return f.orbit[0] === 0 && f.orbit[1] === 0;
    case "camera.pan":
      return f.pan[0] === 0 && f.pan[1] === 0;
    case "camera.zoom":
      return f.zoom === 1;
    case "lens.rotate":
      return !f.dYawDegrees && !f.dPitchDegrees;
    case "lens.focus":
      return !f.dxPx && !f.dyPx && !f.dDepthMm;
    case "lens.radius":
      return "deltaPx" in f && f.deltaPx === 0;
    case "lens.attraction":
    case "lens.fov":
      return "delta" in f && f.delta === 0;
    default:
      return false;
  }
}
