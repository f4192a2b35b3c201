// Alarms in screener mode (PROTOCOL.md 6.10): the threat objects of the Threat Detection Reports that came with the
// bag's scan, and the machine alarms of the server's own candidate search (source "machine", marked as the
// machine's), drawn as boxes over the bag and listed with Confirm and Reject; each answer is a bag.alarm command,
// recorded in the audit trail. Every alarm needs an answer before the bag is decided; a confirmed alarm makes the bag
// suspect and goes into the decision as a mark at its centre.
import { cameraFrame, projectToScreen } from "./vec3.js";

const API_ROOT = "/api/v1";
const SVG_NS = "http://www.w3.org/2000/svg";
// A report may come after its scan: the held bag's alarms are asked for again this often.
const ALARM_POLL_MS = 5000;
// A bag that is no DICOS scan gets no scanner report, only the machine's: its alarms are asked for until the
// machine's report is listed, at most this many times (a scan without calibration, or a server without machine
// alarms, never lists one; a search past its bound is done well within them).
const MACHINE_POLLS = 3;

function element(tag, attributes = {}, text = "") {
  const node = document.createElement(tag);
  for (const [name, value] of Object.entries(attributes)) node.setAttribute(name, value);
  if (text) node.textContent = text;
  return node;
}

function corners(alarm) {
  const out = [];
  for (let i = 0; i < 8; i++) {
    out.push([0, 1, 2].map((a) => ((i >> a) & 1 ? alarm.boxMaxMm[a] : alarm.boxMinMm[a])));
  }
  return out;
}

function centre(alarm) {
  return [0, 1, 2].map((a) => (alarm.boxMinMm[a] + alarm.boxMaxMm[a]) / 2);
}

function isMachine(alarm) {
  return alarm.source === "machine";
}

function describe(alarm) {
  const probability = alarm.probability === null || alarm.probability === undefined ? "" : ` ${Math.round(alarm.probability * 100)} %`;
  const detail = alarm.description ? ` (${alarm.description})` : "";
  const who = isMachine(alarm) ? "machine: " : "";
  return `${who}${alarm.category || "alarm"}${detail}${probability}`;
}

export class AlarmPanel {
  // mode: the ScreenerMode, whose session carries the commands and whose overlay the boxes are drawn on.
  constructor(mode) {
    this.mode = mode;
    this.client = mode.client;
    this.bagId = null;
    this.alarms = [];
    this.reports = [];
    this.pending = new Map(); // command id -> alarm id
    this.pollTimer = 0;
    this.section = element("div", { id: "alarm-panel", class: "alarm-panel" });
    this.section.hidden = true;
    this.heading = element("h3", { id: "alarm-heading" }, "Alarms");
    this.list = element("ul", { id: "alarm-list", class: "alarm-list" });
    this.note = element("p", { id: "alarm-note", class: "detail" });
    this.section.append(this.heading, this.list, this.note);
    const panel = document.getElementById("screening-panel");
    const buttons = panel.querySelector(".button-row");
    buttons.after(this.section);
  }

  // The bag the session holds now (the "bag" reply, or null): its alarms as the reply gave them.
  setBag(message) {
    clearInterval(this.pollTimer);
    this.pending.clear();
    const bag = message?.bag ?? null;
    this.bagId = bag ? bag.id : null;
    this.alarms = message?.alarms ?? [];
    this.reports = [];
    this.machinePolls = 0;
    this.dicos = Boolean(bag?.metadata?.extra?.dicos);
    if (bag) {
      this.pollTimer = setInterval(() => this.refresh(), ALARM_POLL_MS);
      this.refresh();
    }
    this.render();
  }

  // Asks the server for the held bag's reports and alarms (a report may have come after the scan).
  async refresh() {
    const id = this.bagId;
    if (id === null) return;
    try {
      const response = await fetch(`${API_ROOT}/bags/${id}/alarms`);
      if (!response.ok || id !== this.bagId) return;
      const body = await response.json();
      if (id !== this.bagId) return;
      this.alarms = body.alarms;
      this.reports = body.reports;
      // Scanner reports may come at any time; the machine's comes once.
      const machineListed = this.reports.some((r) => r.source === "machine");
      if (!this.dicos && (machineListed || ++this.machinePolls >= MACHINE_POLLS)) clearInterval(this.pollTimer);
      this.render();
      this.mode.drawMarks();
    } catch {
      // The next poll tries again.
    }
  }

  // The replies of bag.alarm; returns whether the message was one.
  onMessage(message) {
    if (message.type === "alarm") {
      this.pending.delete(message.id);
      if (message.bag === this.bagId) {
        this.alarms = this.alarms.map((a) => (a.id === message.alarm.id ? message.alarm : a));
        this.render();
        this.mode.drawMarks();
      }
      return true;
    }
    if (message.type === "error" && this.pending.has(message.id)) {
      this.pending.delete(message.id);
      this.client.flash(`Alarm: ${message.error.message}`, 6000);
      this.render();
      return true;
    }
    return false;
  }

  answer(alarmId, answer) {
    if (this.bagId === null || !this.client.connection.isOpen) return;
    const id = this.client.connection.send("bag.alarm", { alarm: alarmId, answer });
    if (id) this.pending.set(id, alarmId);
    this.render();
  }

  get open() {
    return this.alarms.filter((a) => !a.answer).length;
  }

  // The confirmed alarms as marks of a suspect decision: each at its box's centre.
  confirmedMarks() {
    return this.alarms.filter((a) => a.answer?.answer === "confirmed").map((a) => ({ pointMm: centre(a), label: "other" }));
  }

  render() {
    this.section.hidden = this.alarms.length === 0 && !this.reports.some((r) => r.error);
    this.list.replaceChildren();
    const waiting = new Set(this.pending.values());
    for (const alarm of this.alarms) {
      const item = element("li", { "data-alarm": String(alarm.id), "data-answer": alarm.answer?.answer ?? "open",
                                   "data-source": isMachine(alarm) ? "machine" : "scanner" });
      // Named as its box is labelled on the bag.
      const text = element("span", { class: "alarm-text" }, `A${alarm.id} ${describe(alarm)}`);
      const state = element("span", { class: "alarm-state" },
                            alarm.answer ? ` ${alarm.answer.answer} by ${alarm.answer.user}` : " open");
      const confirm = element("button", { type: "button", class: "alarm-confirm", title: "A threat: the bag is suspect" }, "Confirm");
      const reject = element("button", { type: "button", class: "alarm-reject", title: "No threat there" }, "Reject");
      confirm.disabled = waiting.has(alarm.id) || alarm.answer?.answer === "confirmed";
      reject.disabled = waiting.has(alarm.id) || alarm.answer?.answer === "rejected";
      confirm.addEventListener("click", () => this.answer(alarm.id, "confirmed"));
      reject.addEventListener("click", () => this.answer(alarm.id, "rejected"));
      item.append(text, state, " ", confirm, reject);
      this.list.append(item);
    }
    const unreadable = this.reports.filter((r) => r.error).map((r) => `the scanner's report ${r.fileName} did not read: ${r.error}`);
    const open = this.open;
    this.note.textContent = [open > 0 ? `${open} to answer before deciding.` : this.alarms.length > 0 ? "All answered." : "",
                             ...unreadable].filter(Boolean).join(" ");
  }

  // The boxes at their projection for the newest state's camera, on the marks' overlay.
  draw(svg) {
    const state = this.client.state;
    if (!state || this.alarms.length === 0 || state.volume !== this.mode.volume) return;
    const { width, height } = state.view;
    const frame = cameraFrame(state.view.camera, width, height);
    for (const alarm of this.alarms) {
      const points = corners(alarm).map((p) => projectToScreen(frame, p));
      if (points.some((p) => !p)) continue;
      const xs = points.map((p) => p[0]);
      const ys = points.map((p) => p[1]);
      const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
      const answer = alarm.answer?.answer ?? "open";
      const colour = answer === "confirmed" ? "#ff3b30" : answer === "rejected" ? "#8e8e93" : "#ffcc00";
      const group = document.createElementNS(SVG_NS, "g");
      group.setAttribute("class", "alarm-box");
      group.dataset.alarm = String(alarm.id);
      group.dataset.answer = answer;
      group.dataset.source = isMachine(alarm) ? "machine" : "scanner";
      group.dataset.rect = [x0, y0, x1, y1].map((v) => v.toFixed(1)).join(",");
      const rect = document.createElementNS(SVG_NS, "rect");
      rect.setAttribute("x", x0.toFixed(2));
      rect.setAttribute("y", y0.toFixed(2));
      rect.setAttribute("width", Math.max(x1 - x0, 1).toFixed(2));
      rect.setAttribute("height", Math.max(y1 - y0, 1).toFixed(2));
      rect.setAttribute("fill", "none");
      rect.setAttribute("stroke", colour);
      rect.setAttribute("stroke-width", "2");
      rect.setAttribute("stroke-dasharray", answer === "open" ? "6 3" : "none");
      rect.setAttribute("vector-effect", "non-scaling-stroke");
      const text = document.createElementNS(SVG_NS, "text");
      text.setAttribute("x", (x0 + 2).toFixed(2));
      text.setAttribute("y", Math.max(y0 - 4, 10).toFixed(2));
      text.setAttribute("fill", colour);
      text.setAttribute("font-size", "12");
      text.textContent = `A${alarm.id} ${isMachine(alarm) ? "machine" : alarm.category || ""}`.trim();
      group.append(rect, text);
      svg.append(group);
    }
  }

  inspection() {
    const panel = this;
    return {
      get alarms() { return panel.alarms.map((a) => ({ ...a })); },
      get open() { return panel.open; },
    };
  }
}
