// The supervisor page: polls the queues, the screeners and the audit trail (PROTOCOL.md section 6.3) and shows them;
// replays a bag's recorded still frames.
const API_ROOT = "/api/v1";
const POLL_MS = 2000;
// Records kept on the page; older ones stay in the store (unveil audit export).
const MAX_AUDIT_ROWS = 500;
// A replay shows each frame at least this long.
const REPLAY_STEP_MS = 700;

const byId = (id) => document.getElementById(id);

async function getJson(path) {
  const response = await fetch(API_ROOT + path, { headers: { Accept: "application/json" } });
  const body = await response.json().catch(() => null);
  if (!response.ok) throw new Error(body?.error?.message ?? `${response.status} ${response.statusText}`);
  return body;
}

function time(ms) {
  return ms ? new Date(ms).toISOString().replace("T", " ").slice(0, 19) : "–";
}

function duration(ms) {
  const seconds = Math.max(0, Math.round(ms / 1000));
  return `${Math.floor(seconds / 60)}:${String(seconds % 60).padStart(2, "0")}`;
}

function row(cells, attributes = {}) {
  const tr = document.createElement("tr");
  for (const [name, value] of Object.entries(attributes)) tr.dataset[name] = value;
  for (const cell of cells) {
    const td = document.createElement("td");
    td.textContent = cell;
    tr.append(td);
  }
  return tr;
}

function markText(mark) {
  const point = mark.pointMm.map((v) => v.toFixed(1)).join(", ");
  return `${mark.label ?? "mark"} at (${point}) mm${mark.note ? `: ${mark.note}` : ""}`;
}

// Plays a bag's recorded still frames, each rendered again by the server from the bag's scan, and says whether its
// pixels hash as the audit trail recorded (GET /api/v1/bags/{id}/replay and .../replay/frame).
class ReplayPlayer {
  constructor() {
    this.bag = null;
    this.frames = [];
    this.unreadable = 0;
    this.index = -1;
    this.results = new Map(); // seq -> pixels match
    this.playing = false;
    this.generation = 0; // a new load stops what an older one still does
    this.imageUrl = null;
    byId("replay-form").addEventListener("submit", (event) => {
      event.preventDefault();
      this.load(byId("replay-bag").value, byId("replay-user").value.trim());
    });
    byId("replay-previous").addEventListener("click", () => {
      this.pause();
      this.show(this.index - 1);
    });
    byId("replay-next").addEventListener("click", () => {
      this.pause();
      this.show(this.index + 1);
    });
    byId("replay-play").addEventListener("click", () => (this.playing ? this.pause() : this.play()));
  }

  async load(bag, user) {
    const generation = ++this.generation;
    this.pause();
    this.bag = bag;
    this.frames = [];
    this.results.clear();
    this.index = -1;
    const summary = byId("replay-summary");
    summary.textContent = `Loading the still frames of bag #${bag}…`;
    let list;
    try {
      list = await getJson(`/bags/${encodeURIComponent(bag)}/replay${user ? `?user=${encodeURIComponent(user)}` : ""}`);
    } catch (error) {
      if (generation === this.generation) summary.textContent = `No replay of bag #${bag}: ${error.message}`;
      return;
    }
    if (generation !== this.generation) return;
    this.frames = list.frames.filter((frame) => !frame.error);
    this.unreadable = list.frames.length - this.frames.length;
    byId("replay-player").hidden = this.frames.length === 0;
    if (this.frames.length === 0) {
      summary.textContent = `Bag #${bag} has no recorded still frames${user ? ` by ${user}` : ""}.`;
      return;
    }
    this.showSummary();
    await this.play();
  }

  async show(index) {
    if (index < 0 || index >= this.frames.length) return;
    const generation = this.generation;
    const frame = this.frames[index];
    const match = byId("replay-match");
    let response;
    try {
      response = await fetch(`${API_ROOT}/bags/${encodeURIComponent(this.bag)}/replay/frame?seq=${frame.seq}`);
    } catch (error) {
      response = null;
    }
    if (generation !== this.generation) return;
    this.index = index;
    byId("replay-position").textContent =
      `frame ${index + 1} of ${this.frames.length} · record ${frame.seq} · ${frame.user} · ${time(frame.timeMs)}`;
    if (!response?.ok) {
      const body = await response?.json().catch(() => null);
      this.results.set(frame.seq, false);
      match.dataset.match = "false";
      match.textContent = `not rendered: ${body?.error?.message ?? response?.statusText ?? "the server cannot be reached"}`;
      this.showSummary();
      return;
    }
    const same = response.headers.get("X-Pixels-Match") === "true";
    const image = await response.blob();
    if (generation !== this.generation) return;
    if (this.imageUrl) URL.revokeObjectURL(this.imageUrl);
    this.imageUrl = URL.createObjectURL(image);
    const img = byId("replay-frame");
    img.src = this.imageUrl;
    img.dataset.seq = String(frame.seq);
    this.results.set(frame.seq, same);
    match.dataset.match = String(same);
    match.textContent = same ? "pixels as recorded" : "pixels differ from the recorded frame";
    this.showSummary();
  }

  showSummary() {
    const checked = this.results.size;
    const matched = [...this.results.values()].filter(Boolean).length;
    const summary = byId("replay-summary");
    summary.dataset.frames = String(this.frames.length);
    summary.dataset.checked = String(checked);
    summary.dataset.matched = String(matched);
    summary.textContent = `Bag #${this.bag}: ${this.frames.length} recorded still frame(s)` +
      `${this.unreadable ? ` and ${this.unreadable} unreadable record(s)` : ""}; ` +
      `${matched} of ${checked} replayed match the audit trail.`;
  }

  async play() {
    if (this.playing || this.frames.length === 0) return;
    this.playing = true;
    byId("replay-play").textContent = "Pause";
    const generation = this.generation;
    let index = this.index + 1 < this.frames.length ? this.index + 1 : 0;
    while (this.playing && generation === this.generation && index < this.frames.length) {
      const started = performance.now();
      await this.show(index);
      index += 1;
      const wait = REPLAY_STEP_MS - (performance.now() - started);
      if (wait > 0 && index < this.frames.length) await new Promise((resolve) => setTimeout(resolve, wait));
    }
    if (generation === this.generation) this.pause();
  }

  pause() {
    this.playing = false;
    byId("replay-play").textContent = "Play";
  }
}

class SupervisorPage {
  constructor() {
    this.replay = new ReplayPlayer();
    byId("decisions-table").tBodies[0].addEventListener("click", (event) => {
      const button = event.target.closest("button[data-replay-bag]");
      if (!button) return;
      byId("replay-bag").value = button.dataset.replayBag;
      byId("replay-user").value = button.dataset.replayUser;
      this.replay.load(button.dataset.replayBag, button.dataset.replayUser);
      byId("replay-heading").scrollIntoView({ block: "start" });
    });
    this.auditRows = [];
    this.auditAfter = 0;
    this.auditBag = "";
    byId("audit-bag").addEventListener("change", () => {
      this.auditBag = byId("audit-bag").value;
      this.auditRows = [];
      this.auditAfter = 0;
      this.refresh();
    });
  }

  async start() {
    try {
      const me = await getJson("/whoami");
      byId("signed-in-user").textContent = `${me.user} (${me.role})`;
    } catch (error) {
      byId("supervisor-status").textContent = `Not signed in: ${error.message}`;
      return;
    }
    await this.refresh();
    setInterval(() => this.refresh(), POLL_MS);
  }

  async refresh() {
    try {
      const [screeners, audit, stats] = await Promise.all([getJson("/screeners"), this.fetchAudit(), getJson("/stats")]);
      this.showQueues(screeners.queues);
      this.showHoldings(screeners.holdings);
      this.showFigures(screeners.figures);
      this.showDecisions(screeners.decisions);
      this.showPerformance(stats.screeners);
      this.showAudit(audit);
      byId("supervisor-status").textContent = `Updated ${new Date().toLocaleTimeString()}`;
      document.body.dataset.ready = "true";
    } catch (error) {
      byId("supervisor-status").textContent = `Update failed: ${error.message}`;
    }
  }

  async fetchAudit() {
    const bag = this.auditBag ? `&bag=${encodeURIComponent(this.auditBag)}` : "";
    const page = await getJson(`/audit?after=${this.auditAfter || ""}${bag}&limit=1000`.replace("after=&", ""));
    return page.records;
  }

  showQueues(queues) {
    const body = byId("queues-table").tBodies[0];
    body.replaceChildren(
      row(["level 1", queues.level1.queued, queues.level1.assigned, time(queues.level1.oldestQueuedMs)], { level: "1" }),
      row(["level 2", queues.level2.queued, queues.level2.assigned, time(queues.level2.oldestQueuedMs)], { level: "2" }));
    byId("totals").textContent =
      `Decided: ${queues.decidedClear} clear, ${queues.decidedSuspect} suspect. Rejected scans: ${queues.rejected}.`;
  }

  showHoldings(holdings) {
    const now = Date.now();
    byId("holdings-table").tBodies[0].replaceChildren(...holdings.map((h) =>
      row([h.user, h.role, `#${h.bag}`, h.level, duration(now - h.assignedMs), time(h.leaseExpiresMs)], { user: h.user })));
  }

  showPerformance(screeners) {
    const percent = (v) => (v === null || v === undefined ? "–" : `${Math.round(v * 100)} %`);
    byId("performance-table").tBodies[0].replaceChildren(...screeners.map((s) =>
      row([s.user, s.bags, s.bagsPerHour.toFixed(1), duration(s.medianMsPerBag), duration(s.p90MsPerBag),
           `${s.falseAlarms} (${percent(s.falseAlarmRate)})`, `${s.tipHits} of ${s.tipEvents}`,
           s.tipHitRate95 ? `${percent(s.tipHitRate)} (${percent(s.tipHitRate95[0])}–${percent(s.tipHitRate95[1])})` : "–",
           s.lensBeforeHit,
           s.medianViewedMs === null || s.medianViewedMs === undefined ? "–" : duration(s.medianViewedMs),
           `${s.lensDecisions} of ${s.viewedDecisions}`, s.briefClears], { user: s.user })));
  }

  showFigures(figures) {
    byId("figures-table").tBodies[0].replaceChildren(...figures.map((f) =>
      row([f.user, f.level, f.decisions, f.clear, f.suspect, duration(f.totalDurationMs / Math.max(1, f.decisions)),
           duration(f.maxDurationMs)])));
  }

  showDecisions(decisions) {
    // A level-1 suspect without a level-2 decision in the list waits for review (or is being reviewed).
    const reviewed = new Set(decisions.filter((d) => d.level === 2).map((d) => d.bag));
    const rows = [...decisions].reverse().map((d) => {
      const tr = row([time(d.decidedMs), `#${d.bag}`, d.level, d.user, d.verdict, duration(d.durationMs),
                      d.marks.map(markText).join("; ") || "–"], { bag: String(d.bag), verdict: d.verdict });
      const replay = document.createElement("button");
      replay.type = "button";
      replay.textContent = "Replay";
      replay.dataset.replayBag = String(d.bag);
      replay.dataset.replayUser = d.user;
      replay.setAttribute("aria-label", `Replay ${d.user}'s session on bag ${d.bag}`);
      const cell = document.createElement("td");
      cell.append(replay);
      if (d.level === 1 && d.verdict === "suspect" && !reviewed.has(d.bag)) {
        // The level-2 view of the screener page on this bag (&bag=ID: it asks for the bag by its id, PROTOCOL.md 6.4).
        const review = document.createElement("a");
        review.href = `./?mode=screener&level=2&bag=${encodeURIComponent(d.bag)}`;
        review.textContent = "Review at level 2";
        review.className = "review-link";
        review.dataset.reviewBag = String(d.bag);
        review.setAttribute("aria-label", `Review bag ${d.bag} at level 2 with ${d.user}'s marks`);
        cell.append(" ", review);
      }
      tr.append(cell);
      return tr;
    });
    byId("decisions-table").tBodies[0].replaceChildren(...rows);
  }

  showAudit(records) {
    if (records.length > 0) this.auditAfter = records[records.length - 1].seq;
    this.auditRows.push(...records);
    if (this.auditRows.length > MAX_AUDIT_ROWS) this.auditRows.splice(0, this.auditRows.length - MAX_AUDIT_ROWS);
    const rows = [...this.auditRows].reverse().map((r) =>
      row([r.seq, time(r.timeMs), r.user, r.role, r.bag ?? "–", r.action, JSON.stringify(r.payload).slice(0, 200)],
          { action: r.action }));
    byId("audit-table").tBodies[0].replaceChildren(...rows);
  }
}

new SupervisorPage().start();
