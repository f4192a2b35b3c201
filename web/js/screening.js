// Screener mode (?mode=screener): the queue, the current bag and its timer, marks placed with shift + double-click
// and drawn at their projected position, C to clear, S to mark suspect; the next bag opens by itself.
// ?mode=screener&level=2 reviews level-2 bags, with the earlier decisions' marks (level2_review.js); &bag=ID (the
// supervisor page's link to one suspect bag) asks for that bag first, and says so when it cannot be had.
import { AlarmPanel } from "./alarms.js";
import { Level2Review } from "./level2_review.js";
import { bagMetadataText, PresetMemory } from "./luggage_defaults.js";
import { TipReveal } from "./tip_reveal.js";
import { cameraFrame, projectToScreen } from "./vec3.js";

const API_ROOT = "/api/v1";
const EMPTY_QUEUE_RETRY_MS = 2000;
const SVG_NS = "http://www.w3.org/2000/svg";

function byId(id) {
  return document.getElementById(id);
}

// The bag a level-2 link names (&bag=ID): a positive integer a JavaScript number holds exactly, else null.
function linkedBag(search) {
  const text = new URLSearchParams(search).get("bag");
  if (!text || !/^[1-9][0-9]{0,15}$/.test(text)) return null;
  const id = Number(text);
  return Number.isSafeInteger(id) ? id : null;
}

// Why a named bag cannot be had, in the supervisor's words (the store's codes, PROTOCOL.md 6.8).
const UNAVAILABLE_REASONS = {
  bag_unavailable: "someone else holds it, or it no longer waits at level 2",
  already_decided: "it is decided already",
  bag_rejected: "its scan was rejected",
  unknown_bag: "there is no such bag",
  already_holding: "you hold another bag; decide it first",
  not_permitted: "you may not review it",
};

// Refusals that pass: the same request is sent again later.
const TRANSIENT_CODES = new Set(["busy", "store_unavailable", "rate_limited"]);

function formatDuration(ms) {
  const seconds = Math.max(0, Math.floor(ms / 1000));
  return `${Math.floor(seconds / 60)}:${String(seconds % 60).padStart(2, "0")}`;
}

export class ScreenerMode {
  // client: the UnveilClient, whose session carries the bag commands and whose view shows the bag.
  constructor(client) {
    this.client = client;
    this.bag = null; // the bag held: the "bag" reply's bag
    this.volume = null;
    this.marks = []; // { pointMm, label }
    this.decisions = 0;
    this.pendingId = 0; // the id of the bag command waiting for its reply
    this.retryTimer = 0;
    this.tip = null; // the scored projection shown until the screener goes on: the "decided" reply's tip
    this.reveal = new TipReveal(client); // the lens on the threat and its outline while this.tip is shown
    this.level = new URLSearchParams(location.search).get("level") === "2" ? 2 : 1;
    this.presets = new PresetMemory();
    this.review = this.level === 2 ? new Level2Review(client, { onMarks: () => this.drawMarks() }) : null;
    this.wantedBag = this.level === 2 ? linkedBag(location.search) : null; // asked for before the queue's next
    this.wantedId = 0; // the id of the bag.next that names it
    this.takeNext = byId("bag-take-next");
    this.takeNext.addEventListener("click", () => {
      this.takeNext.hidden = true;
      this.say(null);
      this.requestNext();
    });
    this.status = byId("screening-status");
    this.panel = byId("screening-panel");
    this.panel.hidden = false;
    document.body.classList.add("screener-mode");
    if (this.level === 2) {
      byId("screening-heading").textContent = "Level 2 review";
      byId("bag-suspect").firstChild.textContent = "Confirm ";
      byId("bag-suspect").title = "Confirm the alarm: suspect, with your marks (S)";
    }
    this.svg = byId("mark-overlay");
    this.labelSelect = byId("mark-label");
    byId("bag-clear").addEventListener("click", () => this.decide("clear"));
    byId("bag-suspect").addEventListener("click", () => this.decide("suspect"));
    byId("marks-reset").addEventListener("click", () => this.setMarks([]));
    byId("tip-continue").addEventListener("click", () => this.continueAfterTip());
    document.addEventListener("keydown", (event) => this.onKeyDown(event));
    setInterval(() => this.showTimer(), 1000);
    this.alarms = new AlarmPanel(this); // the scanner's alarms on the bag (alarms.js)
    this.show();
  }

  // The session is (re)connected: ask for a bag (the one held comes back with the same lease).
  onHello() {
    this.requestNext();
  }

  // Replies of the bag commands; returns whether the message was one.
  onMessage(message) {
    if (this.alarms.onMessage(message)) return true;
    if (message.type === "bag") {
      this.onBag(message);
      return true;
    }
    if (message.type === "decided") {
      this.onDecided(message);
      return true;
    }
    // The decided bag's volume leaves the server; the next bag is on its way.
    if (message.type === "error" && message.error?.code === "volume_removed") return true;
    // Another volume may not replace the bag held (PROTOCOL.md 6.4): it stays on screen.
    if (message.type === "error" && message.error?.code === "bag_held") {
      if (this.volume) this.client.keepBagVolume(this.volume);
      this.say(`You hold bag #${this.bag?.id}: it stays on screen until you decide it; the server refused to ` +
               "open another volume.");
      return true;
    }
    if (message.type === "error" && message.id === this.pendingId && this.pendingId !== 0) {
      this.pendingId = 0;
      const code = message.error?.code;
      // A refusal of the linked bag itself; a passing one (busy, the store unreachable) is retried as any other.
      if (message.id === this.wantedId && !TRANSIENT_CODES.has(code)) {
        this.refusedWanted(code, message.error?.message);
        return true;
      }
      if (code === "not_seen") {
        this.say(`Not decided: bag #${this.bag?.id} has not been shown in this view yet. Look at it, then decide.`);
      } else {
        this.client.flash(`Screening: ${message.error.message}`, 6000);
      }
      if (!this.bag) this.retryLater();
      return true;
    }
    return false;
  }

  requestNext() {
    clearTimeout(this.retryTimer);
    if (!this.client.connection.isOpen) return;
    const fields = this.level === 2 ? { level: 2 } : {};
    if (this.wantedBag) fields.bagId = this.wantedBag;
    this.pendingId = this.client.connection.send("bag.next", fields) ?? 0;
    this.wantedId = this.wantedBag ? this.pendingId : 0;
  }

  // The linked bag cannot be had: said on screen, and the next bag of the queue offered instead (not taken by
  // itself, so that the supervisor reads why first).
  refusedWanted(code, serverMessage) {
    const wanted = this.wantedBag;
    this.forgetWanted();
    const reason = UNAVAILABLE_REASONS[code] ?? "the server refused it";
    this.say(`Bag #${wanted} cannot be reviewed: ${reason} (${serverMessage ?? code}).`);
    this.takeNext.hidden = false;
    this.show();
  }

  // The link's bag is asked for once: taken or refused, a reload or reconnection goes on with the queue.
  forgetWanted() {
    this.wantedBag = null;
    this.wantedId = 0;
    const url = new URL(location.href);
    if (url.searchParams.has("bag")) {
      url.searchParams.delete("bag");
      history.replaceState(history.state, "", url);
    }
  }

  retryLater() {
    clearTimeout(this.retryTimer);
    this.retryTimer = setTimeout(() => this.requestNext(), EMPTY_QUEUE_RETRY_MS);
  }

  onBag(message) {
    this.pendingId = 0;
    if (this.wantedId !== 0 && message.id === this.wantedId) this.forgetWanted();
    this.takeNext.hidden = true;
    this.queues = message.queues;
    this.alarms.setBag(message);
    this.review?.load(message.bag);
    if (!message.bag) {
      // Nothing to screen: nothing on screen either.
      if (this.bag || this.client.state) this.client.clearView();
      this.bag = null;
      this.volume = null;
      this.setMarks([]);
      this.show();
      this.retryLater();
      return;
    }
    const changed = !this.bag || this.bag.id !== message.bag.id;
    this.bag = message.bag;
    this.volume = message.volume;
    if (changed) {
      this.setMarks([]);
      this.say(null);
    }
    this.client.openBagVolume(message.volume);
    this.show();
  }

  onDecided(message) {
    this.pendingId = 0;
    if (message.tip) {
      this.onTipScored(message);
      return;
    }
    this.decisions++;
    this.alarms.setBag(null);
    const verdict = message.decision.verdict;
    const after = message.decision.level === 2 ? (verdict === "suspect" ? " (alarm confirmed)" : "") :
      verdict === "suspect" ? " (to level 2)" : "";
    this.client.flash(`Bag ${message.decision.bag}: ${verdict}${after}.`);
    this.say(null);
    this.bag = null;
    this.volume = null;
    this.setMarks([]);
    this.show();
    // The next bag opens by itself.
    this.requestNext();
  }

  // A projected threat, scored: what and where it was, and whether the mark hit it; the view turns to it and the
  // lens opens on it with its outline drawn (tip_reveal.js). The volume keeps the threat until the screener goes
  // on (Continue, or Enter): then the same bag comes back without it, to be decided for real.
  onTipScored(message) {
    const tip = message.tip;
    this.tip = tip;
    this.bag = message.bag ?? this.bag;
    this.setMarks([]);
    const result = byId("tip-result");
    result.textContent = `${tip.hit ? "Found" : "Missed"}. ${tip.message}`;
    result.dataset.hit = String(tip.hit);
    this.reveal.show(tip);
    this.show();
  }

  continueAfterTip() {
    if (!this.tip) return;
    this.tip = null;
    this.reveal.hide();
    this.setMarks([]);
    this.show();
    this.requestNext();
  }

  decide(verdict) {
    if (!this.bag || this.pendingId || this.tip) return;
    // Confirmed scanner alarms are marks of a suspect decision too.
    const marks = [...this.marks, ...this.alarms.confirmedMarks()];
    if (verdict === "suspect" && marks.length === 0) {
      this.client.flash(this.level === 2 ? "Confirm with a mark of your own: shift + double-click on the threat." :
        "Place a mark first: shift + double-click on the threat.", 4000);
      return;
    }
    const fields = { verdict };
    if (verdict === "suspect") {
      fields.marks = marks.map((m) => ({ pointMm: m.pointMm, ...(m.label ? { label: m.label } : {}),
                                         ...(m.note ? { note: m.note } : {}) }));
    }
    this.pendingId = this.client.connection.send("bag.decide", fields) ?? 0;
  }

  onKeyDown(event) {
    if (event.defaultPrevented || event.ctrlKey || event.metaKey || event.altKey) return;
    const target = event.target;
    if (target instanceof HTMLInputElement || target instanceof HTMLTextAreaElement || target instanceof HTMLSelectElement) return;
    const key = event.key.toLowerCase();
    if (key === "enter" && this.tip) {
      event.preventDefault();
      this.continueAfterTip();
    } else if (key === "c") {
      event.preventDefault();
      this.decide("clear");
    } else if (key === "s") {
      event.preventDefault();
      this.decide("suspect");
    }
  }

  // Shift + double-click at session pixel px: the world point there (the server's pick) becomes a mark.
  async placeMark(px) {
    const state = this.client.state;
    if (!this.bag || !state || state.volume !== this.volume) return;
    try {
      const response = await fetch(`${API_ROOT}/pick`, {
        method: "POST",
        headers: { "Content-Type": "application/json" },
        body: JSON.stringify({ ...state.view, volume: state.volume, px }),
      });
      const body = await response.json();
      if (!response.ok) throw new Error(body?.error?.message ?? response.statusText);
      if (!body.hit) {
        this.client.flash("Nothing there to mark.", 3000);
        return;
      }
      const label = this.labelSelect.value || null;
      this.setMarks([...this.marks, { pointMm: body.point, label }]);
    } catch (error) {
      this.client.flash(`Mark not placed: ${error.message}`, 5000);
    }
  }

  setMarks(marks) {
    this.marks = marks;
    this.drawMarks();
    this.show();
    this.client.tour?.render();
  }

  // A mark made elsewhere (the candidate tour's, with the server's point and text) joins the decision's marks.
  addMark(mark) {
    this.setMarks([...this.marks, mark]);
  }

  // The marks at their projection for the newest state's camera: they follow every camera move.
  drawMarks() {
    const state = this.client.state;
    this.svg.replaceChildren();
    if (!state) return;
    const { width, height } = state.view;
    this.svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
    this.svg.setAttribute("preserveAspectRatio", "none");
    const frame = cameraFrame(state.view.camera, width, height);
    this.marks.forEach((mark, index) => {
      const px = projectToScreen(frame, mark.pointMm);
      if (!px) return;
      const group = document.createElementNS(SVG_NS, "g");
      group.setAttribute("class", "mark");
      group.dataset.index = String(index);
      group.dataset.px = `${px[0].toFixed(1)},${px[1].toFixed(1)}`;
      const ring = document.createElementNS(SVG_NS, "circle");
      ring.setAttribute("cx", px[0].toFixed(2));
      ring.setAttribute("cy", px[1].toFixed(2));
      ring.setAttribute("r", "9");
      const text = document.createElementNS(SVG_NS, "text");
      text.setAttribute("x", (px[0] + 12).toFixed(2));
      text.setAttribute("y", (px[1] + 4).toFixed(2));
      text.textContent = `${index + 1}${mark.label ? " " + mark.label : ""}`;
      group.append(ring, text);
      this.svg.append(group);
    });
    this.review?.draw(this.svg, frame);
    this.alarms.draw(this.svg);
    this.reveal.draw(this.svg, frame);
  }

  // A lasting message in the Screening panel (null: none), for refusals the screener must not miss.
  say(text) {
    this.status.textContent = text ?? "";
    this.status.hidden = !text;
  }

  // The transfer function to send after a bag's volume opens (client.js): the preset the screener picked last.
  keptTransferFunction() {
    return this.presets.transferFunction();
  }

  presetChosen(name) {
    if (name && name !== "custom") this.presets.remember(name);
  }

  showTimer() {
    const timer = byId("bag-timer");
    timer.textContent = this.bag?.holder ? formatDuration(Date.now() - this.bag.holder.assignedMs) : "–";
  }

  show() {
    const queued = this.queues ? this.queues[`level${this.level}`].queued : null;
    byId("queue-length").textContent = queued === null ? "–" : String(queued);
    byId("current-bag").textContent = this.bag ? `#${this.bag.id} ${this.bag.fileName}` : "none (waiting for the queue)";
    byId("bag-metadata").textContent = (this.bag && bagMetadataText(this.bag)) ?? "–";
    byId("mark-count").textContent = String(this.marks.length);
    byId("decision-count").textContent = String(this.decisions);
    byId("bag-clear").disabled = !this.bag || Boolean(this.tip);
    byId("bag-suspect").disabled = !this.bag || Boolean(this.tip);
    byId("tip-result").hidden = !this.tip;
    byId("tip-continue").hidden = !this.tip;
    this.panel.dataset.bag = this.bag ? String(this.bag.id) : "";
    this.showTimer();
  }

  inspection() {
    const mode = this;
    return {
      get bag() { return mode.bag; },
      get volume() { return mode.volume; },
      get marks() { return mode.marks.map((m) => ({ ...m })); },
      get decisions() { return mode.decisions; },
      get queues() { return mode.queues; },
      get tip() { return mode.tip ? { ...mode.tip } : null; },
      get reveal() { return mode.reveal.inspection(); },
      get alarms() { return mode.alarms.inspection(); },
      get level() { return mode.level; },
      get review() { return mode.review?.inspection() ?? null; },
      get status() { return mode.status.hidden ? null : mode.status.textContent; },
      get wantedBag() { return mode.wantedBag; },
      get offersNext() { return !mode.takeNext.hidden; },
    };
  }
}
