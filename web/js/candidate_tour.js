// The candidate tour (PROTOCOL.md 5.2, 6.4): the threat-like objects the server found in the volume, listed once it
// opens; N opens the lens on the next (Shift + N the one before), the candidate's box drawn over the frame with its
// number and class; with a bag held, M marks it (the mark goes with the decision) and X skips it and goes on.
import { isTextEntry } from "./input_bindings.js";
import { drawBoxOutline } from "./tip_reveal.js";
import { cameraFrame, projectToScreen } from "./vec3.js";

const SVG_NS = "http://www.w3.org/2000/svg";
// While the server's search is still running (candidates_pending), the list is asked for again this often, this
// many times at most.
const CANDIDATES_RETRY_MS = 1000;
const CANDIDATES_RETRIES = 30;
// Answers that mean no tour on this volume: no calibration, a server that runs no search, or one without the tour.
const UNAVAILABLE_CODES = new Set(["no_calibration", "candidates_unavailable", "unknown_type"]);
// Corners farther apart than this from the box their first four span are drawn as the box round all eight.
const BOX_TOLERANCE_MM = 0.01;

const byId = (id) => document.getElementById(id);
const finite = (v) => typeof v === "number" && Number.isFinite(v);
const isPoint = (p) => Array.isArray(p) && p.length === 3 && p.every(finite);

// Only candidates the tour can show: a positive index, an anchor and the box's eight corners.
function isShowable(candidate) {
  return Boolean(candidate) && typeof candidate === "object" && Number.isInteger(candidate.index) &&
    candidate.index > 0 && isPoint(candidate.anchorMm) && Array.isArray(candidate.outlineMm) &&
    candidate.outlineMm.length === 8 && candidate.outlineMm.every(isPoint);
}

// The corners in BOX_EDGES' order (corner i is corner 0 moved along each edge whose bit i has). The server sends
// them so; corners in another order are drawn as the axis-aligned box round them instead of crossed lines.
function boxCorners(outlineMm) {
  const edge = (bit) => outlineMm[bit].map((v, a) => v - outlineMm[0][a]);
  const ordered = outlineMm.every((corner, i) =>
    corner.every((v, a) => {
      let expected = outlineMm[0][a];
      for (const bit of [1, 2, 4]) if (i & bit) expected += edge(bit)[a];
      return Math.abs(v - expected) <= BOX_TOLERANCE_MM;
    }));
  if (ordered) return outlineMm;
  const lo = [0, 1, 2].map((a) => Math.min(...outlineMm.map((p) => p[a])));
  const hi = [0, 1, 2].map((a) => Math.max(...outlineMm.map((p) => p[a])));
  return Array.from({ length: 8 }, (_, i) => [0, 1, 2].map((a) => ((i >> a) & 1 ? hi[a] : lo[a])));
}

const className = (candidate) => (typeof candidate.class === "string" && candidate.class) || "object";

// "2 metal": how its box is labelled on the frame and named in the list.
export function candidateName(candidate) {
  return `${candidate.index} ${className(candidate)}`;
}

// "83 %, 180 mm long, 2.0 mm thick, 95 g": its score and size as the list shows them.
export function candidateFigures(candidate) {
  const parts = [];
  if (finite(candidate.score)) parts.push(`${Math.round(candidate.score * 100)} %`);
  if (finite(candidate.lengthMm)) parts.push(`${Math.round(candidate.lengthMm)} mm long`);
  if (finite(candidate.thicknessMm)) parts.push(`${candidate.thicknessMm.toFixed(candidate.thicknessMm < 10 ? 1 : 0)} mm thick`);
  if (finite(candidate.massG)) parts.push(`${candidate.massG < 10 ? candidate.massG.toFixed(1) : Math.round(candidate.massG)} g`);
  return parts.join(", ");
}

export class CandidateTour {
  // client: the UnveilClient, whose session carries the tour's commands; its screener mode (when on) holds the
  // bag whose decision the marks go with.
  constructor(client) {
    this.client = client;
    this.volume = null; // the volume the list is of
    this.status = "none"; // "asking", "ready", "unavailable" (no calibration, or a server without the tour), "failed"
    this.note = null; // why the tour is unavailable or failed: the server's message
    this.listId = 0; // the lens.candidates command waiting for its reply
    this.candidates = [];
    this.alarmScore = null;
    this.budgetExceeded = false;
    this.elapsedMs = null;
    this.current = null; // the candidate the lens was opened on last: the state reply's `candidate`
    this.outcomes = new Map(); // index -> "shown", "marked" or "skipped"
    this.steps = new Set(); // lens.candidate commands waiting for their answer
    this.focusPending = false; // a lens a step opened has yet to get the screener's focus transfer function
    this.retries = 0; // lens.candidates asked again while the search was still running
    this.retryTimer = 0;
    this.outcomeCommands = new Map(); // bag.candidate id -> { index, outcome }
    this.panel = byId("candidate-panel");
    // Beside the lens's own panel; a screener finds it under the bag's.
    if (client.screener) byId("screening-panel").after(this.panel);
    this.summary = byId("candidate-summary");
    this.list = byId("candidate-list");
    this.svg = byId("candidate-overlay");
    this.outcomeRow = byId("candidate-outcomes");
    this.buttons = {
      previous: byId("candidate-previous"),
      next: byId("candidate-next"),
      mark: byId("candidate-mark"),
      skip: byId("candidate-skip"),
    };
    this.buttons.previous.addEventListener("click", () => this.step("previous"));
    this.buttons.next.addEventListener("click", () => this.step("next"));
    this.buttons.mark.addEventListener("click", () => this.mark());
    this.buttons.skip.addEventListener("click", () => this.skip());
    this.list.addEventListener("click", (event) => {
      const button = event.target.closest("button[data-index]");
      if (button) this.step(Number(button.dataset.index));
    });
    document.addEventListener("keydown", (event) => this.onKeyDown(event));
    this.render();
  }

  // The session has been sent `open` for `volume` (null: nothing on screen): the list is asked for once, after it.
  volumeOpened(volume) {
    this.volume = volume;
    this.candidates = [];
    this.current = null;
    this.outcomes.clear();
    this.steps.clear();
    this.outcomeCommands.clear();
    this.note = null;
    this.listId = 0;
    this.status = "none";
    this.retries = 0;
    clearTimeout(this.retryTimer);
    if (volume) this.ask();
    this.render();
    this.draw();
  }

  // After the open; its answer is a reply, no frame, and no input for the link's figures.
  ask() {
    if (!this.client.connection.isOpen) return;
    this.listId = this.client.sendWithoutFrame("lens.candidates") ?? 0;
    if (this.listId) this.status = "asking";
  }

  // Replies to the tour's commands; returns whether the message was one (a state is noted and left to the client).
  onMessage(message) {
    if (message.type === "state") {
      // lens.candidate answered with the state itself, the candidate in it.
      if (message.candidate) {
        for (const id of this.steps) if (id <= message.id) this.steps.delete(id);
        this.onShown(message.candidate, message.volume);
      }
      return false;
    }
    const id = message.id;
    const outcome = message.type !== "error" && id !== null ? this.outcomeCommands.get(id) : undefined;
    if (outcome) {
      // bag.candidate's answer ("candidateOutcome").
      this.outcomeCommands.delete(id);
      this.onRecorded(outcome, message);
      return true;
    }
    // lens.candidate answered with a reply of its own (the state follows).
    if (message.type === "candidate") {
      if (this.steps.delete(id)) this.onShown(message.candidate, message.volumeId);
      return true;
    }
    if (message.type === "candidates") {
      if (id !== this.listId || id === 0) return true; // a volume no longer on screen
      this.onList(message);
      return true;
    }
    if (message.type === "error") {
      const error = message.error ?? {};
      if (id !== null && id === this.listId) {
        this.listId = 0;
        this.note = typeof error.message === "string" ? error.message : null;
        if (error.code === "candidates_pending" && this.retries < CANDIDATES_RETRIES) {
          // The search has not finished within the server's wait: ask again in a while.
          this.retries++;
          const volume = this.volume;
          this.retryTimer = setTimeout(() => {
            if (this.volume === volume && this.status === "asking") this.ask();
          }, CANDIDATES_RETRY_MS);
          return true;
        }
        // No calibration (nothing to seek materials by), or a server without the tour: no tour on this volume.
        this.status = UNAVAILABLE_CODES.has(error.code) ? "unavailable" : "failed";
        this.render();
        return true;
      }
      if (this.steps.delete(id)) {
        this.client.flash(`Candidate: ${error.message ?? error.code}`, 5000);
        return true;
      }
      if (this.outcomeCommands.has(id)) {
        this.outcomeCommands.delete(id);
        this.client.flash(`Candidate not recorded: ${error.message ?? error.code}`, 6000);
        this.render();
        return true;
      }
      return false;
    }
    return false;
  }

  onList(message) {
    this.listId = 0;
    if (typeof message.volumeId === "string") this.volume = message.volumeId;
    const list = Array.isArray(message.candidates) ? message.candidates : [];
    this.candidates = list.filter(isShowable);
    this.alarmScore = finite(message.alarmScore) ? message.alarmScore : null;
    this.budgetExceeded = message.budgetExceeded === true;
    this.elapsedMs = finite(message.elapsedMs) ? message.elapsedMs : null;
    this.status = "ready";
    this.render();
  }

  // The lens opened on candidate `shown` of `volume`: its box is drawn from now on.
  onShown(shown, volume) {
    if (!isShowable(shown) || volume !== this.volume) return;
    this.current = this.candidates.find((c) => c.index === shown.index) ?? shown;
    if (!this.outcomes.has(shown.index)) this.outcomes.set(shown.index, "shown");
    this.focusPending = true;
    this.render();
    this.draw();
  }

  // bag.candidate answered: a mark joins the decision's marks.
  onRecorded({ index, outcome }, message) {
    this.outcomes.set(index, outcome);
    if (outcome === "marked") {
      const candidate = this.candidates.find((c) => c.index === index) ?? this.current;
      const given = message.mark;
      const mark = { pointMm: isPoint(given?.pointMm) ? given.pointMm : candidate?.anchorMm, candidate: index,
                     label: typeof given?.label === "string" ? given.label : null };
      if (typeof given?.note === "string") mark.note = given.note;
      if (mark.pointMm) this.client.screener?.addMark(mark);
    }
    this.render();
  }

  // The tour's commands act on the bag shown, not on a scored projection's reveal.
  get usable() {
    return this.status === "ready" && this.candidates.length > 0 && !this.client.screener?.tip;
  }

  // Marks and skips go with a bag held (screener mode).
  get holdsBag() {
    const screener = this.client.screener;
    return Boolean(screener?.bag && screener.volume === this.volume);
  }

  // Opens the lens on candidate `which`: "next", "previous" or an index.
  step(which) {
    if (!this.usable || !this.client.connection.isOpen) return;
    const id = this.client.batcher.send("lens.candidate", { index: which });
    if (id) this.steps.add(id);
  }

  mark() {
    const candidate = this.current;
    if (!this.usable || !this.holdsBag || !candidate) return;
    if (this.isMarked(candidate.index)) {
      this.client.flash(`Candidate ${candidateName(candidate)} is marked already.`, 3000);
      return;
    }
    this.record(candidate.index, "marked");
  }

  // A candidate marked already is not skipped too: X then only goes on.
  skip() {
    const candidate = this.current;
    if (!this.usable || !this.holdsBag || !candidate) return;
    if (this.isMarked(candidate.index) || this.record(candidate.index, "skipped")) this.step("next");
  }

  isMarked(index) {
    return (this.client.screener?.marks ?? []).some((m) => m.candidate === index);
  }

  // Sends the outcome; false while another waits for its answer (one bag command at a time, PROTOCOL.md 6.4).
  record(index, outcome) {
    if (this.outcomeCommands.size > 0) return false;
    const id = this.client.sendWithoutFrame("bag.candidate", { index, outcome });
    if (id) this.outcomeCommands.set(id, { index, outcome });
    this.render();
    return Boolean(id);
  }

  onKeyDown(event) {
    if (event.defaultPrevented || event.ctrlKey || event.metaKey || event.altKey || event.repeat) return;
    if (isTextEntry(event.target) || byId("help-dialog")?.open || !this.usable) return;
    const key = event.key.toLowerCase();
    if (key === "n") {
      event.preventDefault();
      this.step(event.shiftKey ? "previous" : "next");
    } else if (key === "m" && !event.shiftKey && this.holdsBag) {
      event.preventDefault();
      this.mark();
    } else if (key === "x" && !event.shiftKey && this.holdsBag) {
      event.preventDefault();
      this.skip();
    }
  }

  render() {
    this.panel.hidden = this.status === "none" || this.status === "unavailable";
    this.panel.dataset.status = this.status;
    this.list.replaceChildren();
    if (this.status === "asking") {
      this.summary.textContent = "Looking for threat-like objects…";
    } else if (this.status === "failed") {
      this.summary.textContent = `The candidates could not be read${this.note ? `: ${this.note}` : "."}`;
    } else if (this.status === "ready") {
      const count = this.candidates.length;
      this.summary.textContent = (count === 0 ? "No threat-like object found." :
        `${count} candidate${count === 1 ? "" : "s"}, best first. N: the lens on the next.`) +
        (this.elapsedMs !== null ? ` Found in ${Math.round(this.elapsedMs)} ms.` : "") +
        (this.budgetExceeded ? " The search stopped at its time budget: there may be more." : "");
    }
    for (const candidate of this.candidates) {
      const item = document.createElement("li");
      item.dataset.index = String(candidate.index);
      // A mark removed since (Remove marks) leaves the candidate shown, no longer marked.
      const outcome = this.outcomes.get(candidate.index) ?? "";
      item.dataset.outcome = this.isMarked(candidate.index) ? "marked" : outcome === "marked" ? "shown" : outcome;
      item.dataset.current = String(this.current?.index === candidate.index);
      if (this.alarmScore !== null && finite(candidate.score) && candidate.score >= this.alarmScore) item.dataset.alarm = "true";
      const button = document.createElement("button");
      button.type = "button";
      button.dataset.index = String(candidate.index);
      button.textContent = candidateName(candidate);
      button.title = "Open the lens on this candidate";
      const figures = document.createElement("span");
      figures.className = "candidate-figures";
      figures.textContent = ` ${candidateFigures(candidate)}`;
      const why = document.createElement("span");
      why.className = "candidate-why";
      why.textContent = typeof candidate.why === "string" ? candidate.why : "";
      item.append(button, figures, why);
      this.list.append(item);
    }
    const usable = this.usable;
    const outcomeOff = !usable || !this.holdsBag || !this.current || this.outcomeCommands.size > 0;
    this.buttons.previous.disabled = !usable;
    this.buttons.next.disabled = !usable;
    this.outcomeRow.hidden = !this.client.screener;
    this.buttons.mark.disabled = outcomeOff;
    this.buttons.skip.disabled = outcomeOff;
  }

  // The candidate's box over the frame for the newest state's camera (its own overlay: the marks' is redrawn by
  // the screener mode alone).
  draw() {
    const state = this.client.state;
    this.svg.replaceChildren();
    if (!state || !this.current || state.volume !== this.volume) return;
    if (this.focusPending && state.view.lens) {
      // The screener's transfer function inside the lens, when one is on, applies to the lens a step opened too.
      this.focusPending = false;
      this.client.sendFocusTransferFunction();
    }
    const { width, height } = state.view;
    this.svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
    this.svg.setAttribute("preserveAspectRatio", "none");
    const frame = cameraFrame(state.view.camera, width, height);
    const corners = boxCorners(this.current.outlineMm).map((corner) => projectToScreen(frame, corner));
    const group = document.createElementNS(SVG_NS, "g");
    group.setAttribute("class", "candidate-outline");
    group.dataset.index = String(this.current.index);
    drawBoxOutline(group, corners, candidateName(this.current), 12);
    this.svg.append(group);
  }

  inspection() {
    return {
      status: this.status,
      note: this.note,
      volume: this.volume,
      candidates: this.candidates.map((c) => ({ ...c })),
      current: this.current ? { ...this.current } : null,
      outcomes: Object.fromEntries(this.outcomes),
      alarmScore: this.alarmScore,
      budgetExceeded: this.budgetExceeded,
    };
  }
}
