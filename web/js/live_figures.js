// The Live figures panel: frames per second, command-to-frame latency, frame size and JPEG quality.
const REFRESH_MS = 250;
const byId = (id) => document.getElementById(id);

export class LiveFigures {
  constructor() {
    this.drawTimes = [];
    this.latencyMs = null;
    this.lastHeader = null;
    this.serverStats = null;
    this.clientSkipped = 0;
    this.refreshTimer = 0;
  }

  frameDrawn(header, latencyMs, clientSkipped) {
    const now = performance.now();
    this.drawTimes.push(now);
    while (this.drawTimes.length && now - this.drawTimes[0] > 1000) this.drawTimes.shift();
    if (latencyMs !== null) this.latencyMs = latencyMs;
    this.lastHeader = header;
    this.clientSkipped = clientSkipped;
    this.scheduleRefresh();
  }

  stats(message) {
    this.serverStats = message;
    this.scheduleRefresh();
  }

  scheduleRefresh() {
    if (this.refreshTimer) return;
    this.refreshTimer = setTimeout(() => {
      this.refreshTimer = 0;
      this.refresh();
    }, REFRESH_MS);
  }

  get framesPerSecond() {
    const now = performance.now();
    while (this.drawTimes.length && now - this.drawTimes[0] > 1000) this.drawTimes.shift();
    return this.drawTimes.length;
  }

  refresh() {
    const h = this.lastHeader;
    const server = this.serverStats;
    byId("figure-fps").textContent =
      `${this.framesPerSecond} shown` + (server ? `, ${server.fps.toFixed(1)} sent` : "");
    byId("figure-latency").textContent = this.latencyMs === null ? "—" : `${Math.round(this.latencyMs)} ms`;
    if (h) {
      const kind = h.still ? "still" : "interactive";
      byId("figure-size").textContent =
        `${h.imageWidth}×${h.imageHeight} px, ${(h.payloadBytes / 1024).toFixed(1)} KiB (${kind})`;
      byId("figure-quality").textContent = String(h.jpegQuality);
      byId("figure-render").textContent = `${h.renderMs.toFixed(1)} ms + ${h.encodeMs.toFixed(1)} ms encoding`;
    }
    byId("figure-dropped").textContent =
      `${server ? server.dropped : 0} by the server, ${this.clientSkipped} by the client`;
    // While frames flow the window moves; refresh once more so that the rate decays to 0 when they stop.
    if (this.drawTimes.length) this.scheduleRefresh();
  }
}
