// The supervisor page: polls the queues, the screeners and the audit trail (PROTOCOL.md section 6.3) and shows them.
const API_ROOT = "/api/v1";
const POLL_MS = 2000;
// Records kept on the page; older ones stay in the store (unveil audit export).
const MAX_AUDIT_ROWS = 500;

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

class SupervisorPage {
  constructor() {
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
           s.lensBeforeHit], { user: s.user })));
  }

  showFigures(figures) {
    byId("figures-table").tBodies[0].replaceChildren(...figures.map((f) =>
      row([f.user, f.level, f.decisions, f.clear, f.suspect, duration(f.totalDurationMs / Math.max(1, f.decisions)),
           duration(f.maxDurationMs)])));
  }

  showDecisions(decisions) {
    const rows = [...decisions].reverse().map((d) =>
      row([time(d.decidedMs), `#${d.bag}`, d.level, d.user, d.verdict, duration(d.durationMs),
           d.marks.map(markText).join("; ") || "–"], { bag: String(d.bag), verdict: d.verdict }));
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
