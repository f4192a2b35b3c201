// Level-2 review (?mode=screener&level=2): the bag's earlier decisions (GET /api/v1/bags/{id}, supervisors and
// administrators) beside the bag, with who decided, their verdict and marks; the marks are drawn on the bag, and one
// click on a mark, on screen or in the list, opens the lens on it. The reviewer decides with marks of their own; the
// earlier decisions stay in the record as they are.
import { drawEarlierMarks, earlierMarkText } from "./bag_marks.js";

const API_ROOT = "/api/v1";

const byId = (id) => document.getElementById(id);

function duration(ms) {
  const seconds = Math.max(0, Math.round(ms / 1000));
  return `${Math.floor(seconds / 60)}:${String(seconds % 60).padStart(2, "0")}`;
}

export class Level2Review {
  // client: the UnveilClient (its lens and its newest state); onMarks(): the marks changed (redraw the overlay).
  constructor(client, { onMarks }) {
    this.client = client;
    this.onMarks = onMarks;
    this.bagId = null;
    this.decisions = []; // the bag's decisions before this review, oldest first
    this.marks = []; // { pointMm, label, note, user, level, number }
    this.loading = 0; // a newer load makes an older answer stale
    // The bag a link of the supervisor page named (?bag=ID): the queue still hands out its oldest bag first.
    this.wanted = Number(new URLSearchParams(location.search).get("bag")) || null;
    this.section = byId("review-section");
    this.section.hidden = false;
    this.summary = byId("review-summary");
    this.list = byId("review-marks");
    this.list.addEventListener("click", (event) => {
      const button = event.target.closest("button[data-mark]");
      if (button) this.openLensOn(Number(button.dataset.mark));
    });
  }

  // The bag the queue handed out (null: none): its history, read once per bag.
  async load(bag) {
    const id = bag?.id ?? null;
    if (id === this.bagId) return;
    const generation = ++this.loading;
    this.bagId = id;
    this.decisions = [];
    this.marks = [];
    this.show(id === null ? "No bag." : `Reading the decisions on bag #${id}…`);
    if (id === null) return;
    let history;
    try {
      const response = await fetch(`${API_ROOT}/bags/${encodeURIComponent(id)}`, { headers: { Accept: "application/json" } });
      history = await response.json().catch(() => null);
      if (!response.ok) throw new Error(history?.error?.message ?? `${response.status} ${response.statusText}`);
    } catch (error) {
      if (generation === this.loading) this.show(`The earlier decisions on bag #${id} could not be read: ${error.message}`);
      return;
    }
    if (generation !== this.loading) return;
    this.decisions = (history.decisions ?? []).filter((d) => d.level < 2).sort((a, b) => a.decidedMs - b.decidedMs);
    this.marks = this.decisions.flatMap((d) =>
      d.marks.map((m, i) => ({ pointMm: m.pointMm, label: m.label ?? null, note: m.note ?? null, user: d.user,
                               level: d.level, number: i + 1 })));
    this.show(null);
  }

  // Opens the lens on earlier mark `index`: a pick at its projection, then a focus step onto the point itself.
  openLensOn(index) {
    const mark = this.marks[index];
    if (!mark) return;
    if (!this.client.openLensOnPoint(mark.pointMm)) {
      this.client.flash(`${earlierMarkText(mark)} is outside the view: turn or zoom out to bring it in.`, 4000);
      return;
    }
    this.list.querySelectorAll("li").forEach((li) => li.classList.toggle("selected", li.dataset.mark === String(index)));
  }

  draw(svg, frame) {
    drawEarlierMarks(svg, frame, this.marks, (index) => this.openLensOn(index));
  }

  show(message) {
    this.list.replaceChildren();
    this.section.dataset.bag = this.bagId === null ? "" : String(this.bagId);
    if (message !== null) {
      this.summary.textContent = message;
      this.onMarks();
      return;
    }
    const order = this.wanted !== null && this.wanted !== this.bagId
      ? `You asked for bag #${this.wanted}; the level-2 queue hands out its oldest bag first, #${this.bagId}. ` : "";
    this.wanted = null;
    this.summary.textContent = order + (this.decisions.length === 0
      ? `Bag #${this.bagId} has no earlier decision.`
      : this.decisions.map((d) => `Level ${d.level}: ${d.user} (${d.role}) decided ${d.verdict} after ` +
                                  `${duration(d.durationMs)}, ${d.marks.length} mark${d.marks.length === 1 ? "" : "s"}.`)
        .join(" "));
    this.marks.forEach((mark, index) => {
      const li = document.createElement("li");
      li.dataset.mark = String(index);
      const button = document.createElement("button");
      button.type = "button";
      button.dataset.mark = String(index);
      button.textContent = "Lens";
      button.title = "Open the lens on this mark";
      button.setAttribute("aria-label", `Open the lens on ${earlierMarkText(mark)}`);
      const text = document.createElement("span");
      text.textContent = earlierMarkText(mark) + (mark.note ? `: ${mark.note}` : "");
      li.append(button, text);
      this.list.append(li);
    });
    this.onMarks();
  }

  inspection() {
    return { bag: this.bagId, decisions: this.decisions.map((d) => ({ ...d })), marks: this.marks.map((m) => ({ ...m })) };
  }
}
