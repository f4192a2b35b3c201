// The screener's interface overhead per bag, measured in the real web client in headless Chromium: the inputs a
// clear, a suspect and a TIP bag need from the bag shown to the decision done, and the waits the interface imposes
// between them; then a supervisor's level-2 review of the suspect bags, "next" to first frame.
//
//   node bench/web/shift_overhead.mjs [--bags N] [--tip-rate R] [--tip-seed S] [--size VOXELS] [--out FILE.json]
//
// Needs what the web tests need (tests/web/README.md: `npm ci` there, Debian's chromium, a built `unveil`); the
// same variables choose them (UNVEIL_BINARY, UNVEIL_WEB_DIR, UNVEIL_CHROMIUM). It starts `unveil serve --backend
// cpu --auth tokens` with a fresh state folder and an inbox of N packed suitcases (SIZE^3 uint16 in the packer's
// scale, so that threat image projection knows their materials; default 40 bags of 112^3), `--tip-rate R` (default
// 0.3) and `--tip-seed S` (default 7, so that a run can be repeated), and signs in a screener and a supervisor on the sign-in form.
//
// Level 1, one bag after the other, as fast as the interface lets a screener go (no looking time): a bag with a
// projected threat (the supervisor's trail says which; the screener is not told) is cleared (C), its reveal is
// waited for (the glide, the lens opening on the threat), Continue (Enter) brings the bag back without it, and C
// clears it; of the other bags every second one is cleared (C), the others marked at the middle of the frame
// (shift + double-click) and decided suspect (S), so that they go to level 2. Level 2: the supervisor's page takes
// each suspect bag (?mode=screener&level=2), and clears one (C) or confirms the next with a mark of its own (S).
//
// Every time is taken in the page (performance.now(); the page's WebSocket, its canvas and its keys are watched,
// the client is not changed): an input is a key press (modifiers held not counted) or a click (a double-click is
// one), counted from the bag's first frame to the answer of its decision. The waits:
//   next to first frame      the client's bag.next sent, to the first frame of that bag drawn on the canvas
//   first frame to still     the first frame, to the first still frame (full size, no lens animation)
//   mark                     the shift + double-click, to the mark drawn (POST /api/v1/pick)
//   reveal                   TIP: the decision's key, to the reveal shown (lens open on the threat), and to its
//                            first still frame with the lens settled
//   continue                 TIP: Enter, to the bag's first frame again (without the threat)
//   decision to answer       the final decision's key, to the server's answer (decided)
//   decision to next bag's frame  the final decision's key, to the next bag's first frame
// The overhead of a bag is the sum of the waits that are its own: next to first frame, decision to answer, and for
// a suspect bag its mark, for a TIP bag its settled reveal and continue (the first frame to still is not in it: the
// first frame shows the bag already, at a lower quality). Decision to next bag's frame is the wait a screener sees
// between two bags; it holds the next bag's next to first frame, whatever kind that bag is. p99 over fewer than 100
// bags is their largest. It prints a table (p50 / p99 per kind, in seconds) and writes every bag's figures and the
// machine's load to --out (default build/bench-results/shift_overhead.json); the server's state and inbox, and each
// page's log of moments (level1_log.json, level2_log.json), go to shift_overhead/ beside it.
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { mkdirSync, rmSync, writeFileSync } from "node:fs";
import { cpus, loadavg } from "node:os";
import { dirname, join } from "node:path";

import { launchBrowser } from "../../tests/web/support/browser.mjs";
import { missingPrerequisite, sourceDir, unveilBinary, webDir } from "../../tests/web/support/environment.mjs";
import { startServer } from "../../tests/web/support/unveil_server.mjs";

const VIEWPORT = { width: 960, height: 600 };
// How long one wait may take before the bench gives up on the run.
const STEP_TIMEOUT_MS = 60000;

function options(argv) {
  const o = { bags: 40, tipRate: 0.3, tipSeed: 7, size: 112, out: join(sourceDir, "build", "bench-results", "shift_overhead.json") };
  for (let i = 0; i < argv.length; i += 2) {
    const [name, value] = [argv[i], argv[i + 1]];
    if (value === undefined) throw new Error(`${name} needs a value`);
    if (name === "--bags") o.bags = Number(value);
    else if (name === "--tip-rate") o.tipRate = Number(value);
    else if (name === "--tip-seed") o.tipSeed = Number(value);
    else if (name === "--size") o.size = Number(value);
    else if (name === "--out") o.out = value;
    else throw new Error(`unknown option ${name}`);
  }
  if (!(o.bags >= 2 && o.bags <= 500)) throw new Error("--bags: 2 to 500");
  if (!(o.tipRate >= 0 && o.tipRate <= 1)) throw new Error("--tip-rate: 0 to 1");
  if (!(o.size >= 64 && o.size <= 256)) throw new Error("--size: 64 to 256");
  return o;
}

// A suitcase in the packer's scale, marked as packed (its materials known to threat image projection): a plastic
// shell, a fabric floor and a ceramic screen across it, as the web tests' TIP bag; `name` makes its bytes its own.
function packedBag(n, name) {
  const spacing = 2.5;
  const scale = 60000; // the packer's full scale (kBagValueScale)
  const extent = n * spacing;
  const header = `NRRD0004\ntype: uint16\ndimension: 3\nsizes: ${n} ${n} ${n}\nspacings: ${spacing} ${spacing} ${spacing}\n` +
                 `encoding: raw\nendian: little\nunveil_pack_description:=${name}\n\n`;
  const data = Buffer.alloc(n * n * n * 2);
  const inBox = (p, lo, hi) => p.every((v, i) => v >= lo[i] && v <= hi[i]);
  for (let z = 0; z < n; z++) {
    for (let y = 0; y < n; y++) {
      for (let x = 0; x < n; x++) {
        const p = [(x + 0.5) * spacing, (y + 0.5) * spacing, (z + 0.5) * spacing];
        let value = 0;
        if (inBox(p, [2, 2, 2], [extent - 2, extent - 2, extent - 2]) && !inBox(p, [5, 5, 5], [extent - 5, extent - 5, extent - 5])) value = 0.33;
        if (inBox(p, [5, 5, 5], [extent - 5, extent - 5, 0.25 * extent])) value = 0.18;
        if (inBox(p, [5, 0.35 * extent, 0.25 * extent], [extent - 5, 0.35 * extent + 10, 0.8 * extent])) value = 0.55;
        data.writeUInt16LE(Math.round(value * scale), 2 * ((z * n + y) * n + x));
      }
    }
  }
  return Buffer.concat([Buffer.from(header), data]);
}

function newToken(tokensFile, user, role) {
  const made = spawnSync(unveilBinary, ["token", "new", "--user", user, "--role", role, "--tokens-file", tokensFile],
                         { encoding: "utf8" });
  if (made.status !== 0) throw new Error(made.stderr);
  return made.stdout.trim();
}

// Runs in the page before its scripts: logs the inputs, the session's commands and replies, the frames drawn and
// the reveal's phases, each with performance.now().
function watchPage() {
  const log = { inputs: [], sent: [], received: [], frames: [], phases: [], marks: [] };
  window.__overhead = log;
  const modifiers = new Set(["Shift", "Control", "Alt", "Meta"]);
  document.addEventListener("keydown", (e) => {
    if (e.isTrusted && !e.repeat && !modifiers.has(e.key)) log.inputs.push({ t: performance.now(), kind: "key", key: e.key });
  }, true);
  document.addEventListener("click", (e) => {
    // The client's own clicks (the reveal presses the see-through button) are not the screener's.
    if (e.isTrusted && e.detail <= 1) log.inputs.push({ t: performance.now(), kind: "click" });
  }, true);
  document.addEventListener("dblclick", (e) => {
    if (e.isTrusted) log.inputs.push({ t: performance.now(), kind: "dblclick", counted: false });
  }, true);
  const Plain = window.WebSocket;
  window.WebSocket = class extends Plain {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (event) => {
        if (typeof event.data !== "string") return;
        const m = JSON.parse(event.data);
        log.received.push({ t: performance.now(), type: m.type, id: m.id, bag: m.bag?.id ?? null, tip: Boolean(m.tip),
                            code: m.error?.code ?? null });
      });
    }
    send(text) {
      try {
        const m = JSON.parse(text);
        if (m.type !== "camera" && m.type !== "quality") {
          log.sent.push({ t: performance.now(), type: m.type, id: m.id, volume: m.volume ?? null });
        }
      } catch {
        // not JSON: not a command
      }
      return super.send(text);
    }
  };
  const drawImage = CanvasRenderingContext2D.prototype.drawImage;
  CanvasRenderingContext2D.prototype.drawImage = function (...args) {
    const result = drawImage.apply(this, args);
    if (this.canvas.id === "frame") {
      const t = performance.now();
      // The client sets the frame's header right after drawing it.
      queueMicrotask(() => {
        const f = window.unveil?.lastFrame;
        log.frames.push({ t, id: f?.lastCommandId ?? -1, still: Boolean(f?.still), lensAnimating: Boolean(f?.lensAnimating),
                          lensOpen: Boolean(f?.lensOpen) });
      });
    }
    return result;
  };
  // The reveal's phase (the stage's data-tip-reveal) and the marks drawn (the overlay is redrawn when they change).
  new MutationObserver(() => {
    const t = performance.now();
    const phase = document.getElementById("stage")?.dataset.tipReveal;
    if (phase && phase !== log.phases.at(-1)?.phase) log.phases.push({ t, phase });
    const marks = window.unveil?.screener?.marks.length;
    if (marks !== undefined && marks !== log.marks.at(-1)?.n) log.marks.push({ t, n: marks });
  }).observe(document, { subtree: true, childList: true, attributes: true, attributeFilter: ["data-tip-reveal"] });
}

async function signIn(page, url, token) {
  await page.goto(url);
  await page.waitForSelector("#sign-in-dialog:not([hidden])", { timeout: 20000 });
  await page.fill("#sign-in-token", token);
  await page.click("#sign-in-form button[type=submit]");
  await page.waitForSelector("#sign-in-dialog", { state: "hidden", timeout: 20000 });
  // The sign-in's own click and Enter are not the bags' inputs.
  await page.evaluate(() => (window.__overhead.inputs.length = 0));
}

// Waits until the page holds a bag other than `previousId` (or the same again, when `again`), its volume opened
// after the page's moment `sinceT` and a still frame of it drawn; returns the bag, or null once the queue of
// `level` is empty.
async function nextBagShown(page, { previousId, again = false, level = 1, sinceT = 0 }) {
  const handle = await page.waitForFunction(({ previousId, again, level, sinceT }) => {
    const u = window.unveil;
    const s = u?.screener;
    if (!s) return false;
    if (!s.bag && s.queues && s.queues[`level${level}`].queued === 0 && s.queues[`level${level}`].assigned === 0) return "empty";
    if (!s.bag || s.tip || (again ? s.bag.id !== previousId : s.bag.id === previousId)) return false;
    const f = u.lastFrame;
    if (!u.state || u.state.volume !== `bag-${s.bag.id}` || !f || !f.still || f.lensAnimating) return false;
    // The frame shows the bag's volume: its last command is at or after the bag's open.
    const open = window.__overhead.sent.filter((c) => c.type === "open" && c.volume === `bag-${s.bag.id}`).at(-1);
    return open && open.t >= sinceT && f.lastCommandId >= open.id && u.state.id >= open.id && !u.restoring ? s.bag.id : false;
  }, { previousId, again, level, sinceT }, { timeout: STEP_TIMEOUT_MS, polling: 10 });
  const value = await handle.jsonValue();
  return value === "empty" ? null : value;
}

async function stageMiddle(page) {
  const box = await page.locator("#stage").boundingBox();
  return { x: box.x + box.width / 2, y: box.y + box.height / 2 };
}

// Shift + double-click at the middle of the frame, then waits for the mark.
async function markMiddle(page) {
  const before = await page.evaluate(() => window.unveil.screener.marks.length);
  const { x, y } = await stageMiddle(page);
  await page.keyboard.down("Shift");
  await page.mouse.dblclick(x, y);
  await page.keyboard.up("Shift");
  await page.waitForFunction((n) => window.unveil.screener.marks.length > n, before, { timeout: STEP_TIMEOUT_MS, polling: 10 });
}

async function press(page, key) {
  await page.locator("#stage").focus();
  await page.keyboard.press(key);
}

async function waitDecisions(page, n) {
  try {
    await page.waitForFunction((n) => window.unveil.screener.decisions >= n, n, { timeout: STEP_TIMEOUT_MS, polling: 10 });
  } catch (error) {
    const said = await page.evaluate(() => ({ status: window.unveil.screener.status, tip: window.unveil.screener.tip,
                                              message: document.getElementById("stage-message").textContent }));
    throw new Error(`no decision: the page says ${JSON.stringify(said)}`, { cause: error });
  }
}

// The page's log, cut into bags: for each bag handed out, its figures (milliseconds), from the moments logged.
function analyse(log, plan) {
  const firstAfter = (list, t, test = () => true) => list.find((e) => e.t >= t && test(e));
  const lastBefore = (list, t, test = () => true) => list.filter((e) => e.t <= t && test(e)).at(-1);
  const frameOf = (open) => open && firstAfter(log.frames, open.t, (f) => f.id >= open.id);
  const stillOf = (open) => open && firstAfter(log.frames, open.t, (f) => f.id >= open.id && f.still && !f.lensAnimating);
  // Every bag reply with a bag, matched to the bag.next that asked for it, the open that followed, its first frame.
  const shows = [];
  for (const reply of log.received.filter((m) => m.type === "bag" && m.bag !== null)) {
    const next = log.sent.find((c) => c.type === "bag.next" && c.id === reply.id);
    const open = firstAfter(log.sent, reply.t, (c) => c.type === "open" && c.volume === `bag-${reply.bag}`);
    shows.push({ bag: reply.bag, next, reply, open, frame: frameOf(open), still: stillOf(open) });
  }
  const decided = log.received.filter((m) => m.type === "decided");
  const bags = [];
  for (const p of plan) {
    const mine = shows.filter((s) => s.bag === p.bag);
    const first = mine[0];
    const answers = decided.filter((d) => log.sent.some((c) => c.type === "bag.decide" && c.id === d.id) &&
                                           d.t >= first.frame.t && d.t <= (p.doneAt ?? Infinity));
    const final = answers.find((d) => !d.tip);
    const decideKey = lastBefore(log.inputs, final.t, (i) => i.kind === "key");
    const nextShow = shows.find((s) => s.reply.t > final.t && s.bag !== p.bag);
    const inputs = log.inputs.filter((i) => i.counted !== false && i.t >= first.frame.t && i.t <= final.t).length;
    const b = {
      bag: p.bag, kind: p.kind, inputs,
      nextToFirstFrameMs: first.next && first.frame ? first.frame.t - first.next.t : null,
      firstStillMs: first.still ? first.still.t - first.frame.t : null,
      decideAnswerMs: final.t - decideKey.t,
      decisionToNextFrameMs: nextShow?.frame ? nextShow.frame.t - decideKey.t : null,
    };
    const markInput = firstAfter(log.inputs, first.frame.t, (i) => i.kind === "dblclick" && i.t <= final.t);
    const marked = markInput && firstAfter(log.marks, markInput.t, (m) => m.n > 0);
    if (marked) b.markMs = marked.t - markInput.t;
    if (p.kind === "tip") {
      const scored = answers.find((d) => d.tip);
      const key = lastBefore(log.inputs, scored.t, (i) => i.kind === "key");
      const shown = firstAfter(log.phases, key.t, (ph) => ph.phase === "shown");
      const settled = shown && firstAfter(log.frames, shown.t, (f) => f.lensOpen && f.still && !f.lensAnimating);
      const enter = firstAfter(log.inputs, settled.t, (i) => i.key === "Enter");
      const back = mine.find((s) => s.reply.t > enter.t);
      b.revealShownMs = shown.t - key.t;
      b.revealSettledMs = settled.t - key.t;
      b.continueToFrameMs = back.frame.t - enter.t;
    }
    const waits = [b.nextToFirstFrameMs, b.decideAnswerMs, b.markMs ?? 0, b.revealSettledMs ?? 0, b.continueToFrameMs ?? 0];
    b.overheadMs = waits.reduce((a, v) => a + v, 0);
    bags.push(b);
  }
  return bags;
}

function percentile(values, q) {
  const v = values.filter((x) => x !== null && x !== undefined).sort((a, b) => a - b);
  if (v.length === 0) return null;
  return v[Math.min(v.length - 1, Math.max(0, Math.ceil(q * v.length) - 1))];
}

function summary(bags) {
  const kinds = [...new Set(bags.map((b) => b.kind))];
  const fields = ["inputs", "nextToFirstFrameMs", "firstStillMs", "decideAnswerMs", "markMs", "revealShownMs",
                  "revealSettledMs", "continueToFrameMs", "overheadMs", "decisionToNextFrameMs"];
  const rows = {};
  for (const kind of kinds) {
    const of = bags.filter((b) => b.kind === kind);
    rows[kind] = { bags: of.length };
    for (const f of fields) {
      const values = of.map((b) => b[f]);
      if (values.every((x) => x === undefined || x === null)) continue;
      rows[kind][f] = { p50: percentile(values, 0.5), p99: percentile(values, 0.99), min: percentile(values, 0) };
    }
  }
  return rows;
}

function printSummary(title, rows) {
  const s = (v) => (v === null || v === undefined ? "-" : (v / 1000).toFixed(3));
  console.log(`\n${title} (seconds, p50 / p99)`);
  const columns = [["next to first frame", "nextToFirstFrameMs"], ["first frame to still", "firstStillMs"],
                   ["decision to answer", "decideAnswerMs"], ["mark", "markMs"], ["reveal shown", "revealShownMs"],
                   ["reveal settled", "revealSettledMs"], ["continue to frame", "continueToFrameMs"],
                   ["overhead per bag", "overheadMs"], ["decision to next bag's frame", "decisionToNextFrameMs"]];
  console.log(`| kind | bags | inputs | ${columns.map((c) => c[0]).join(" | ")} |`);
  console.log(`| --- | --- | --- |${columns.map(() => " --- |").join("")}`);
  for (const [kind, r] of Object.entries(rows)) {
    const pair = (f) => (r[f] ? `${s(r[f].p50)} / ${s(r[f].p99)}` : "-");
    const inputs = r.inputs.p50 === r.inputs.p99 ? String(r.inputs.p50) : `${r.inputs.p50} / ${r.inputs.p99}`;
    console.log(`| ${kind} | ${r.bags} | ${inputs} | ${columns.map((c) => pair(c[1])).join(" | ")} |`);
  }
}

async function main() {
  const o = options(process.argv.slice(2));
  const missing = missingPrerequisite("chromium");
  if (missing) {
    console.error(`shift_overhead: needs ${missing}`);
    process.exit(77);
  }
  const root = join(dirname(o.out), "shift_overhead");
  rmSync(root, { recursive: true, force: true });
  const inbox = join(root, "inbox");
  mkdirSync(inbox, { recursive: true });
  const tokensFile = join(root, "tokens.json");
  const screenerToken = newToken(tokensFile, "sam", "screener");
  const supervisorToken = newToken(tokensFile, "sue", "supervisor");
  for (let i = 0; i < o.bags; i++) writeFileSync(join(inbox, `bag-${String(i).padStart(4, "0")}.nrrd`), packedBag(o.size, `bench bag ${i}`));
  const server = await startServer({
    demoSize: 0,
    startTimeoutMs: 120000,
    extraArgs: ["--auth", "tokens", "--tokens-file", tokensFile, "--state-dir", join(root, "state"), "--inbox", inbox,
                "--tip-rate", String(o.tipRate), "--tip-seed", String(o.tipSeed)],
  });
  const asSupervisor = async (path) =>
    (await fetch(new URL(path, server.url), { headers: { Authorization: `Bearer ${supervisorToken}` } })).json();
  // Every scan queued before the screener starts: intake is not what is measured.
  for (const until = Date.now() + 120000; ;) {
    const q = (await asSupervisor("/api/v1/bags?limit=1")).queues;
    if (q.level1.queued >= o.bags) break;
    if (Date.now() > until) throw new Error(`only ${q.level1.queued} of ${o.bags} bags queued`);
    await new Promise((r) => setTimeout(r, 200));
  }
  const tipped = async (bag) => (await asSupervisor(`/api/v1/audit?bag=${bag}&limit=1000`)).records.some((r) => r.action === "tip.projected");

  const results = { date: new Date().toISOString(), options: o, binary: unveilBinary, webDir, cpus: cpus().length,
                    loadAtStart: loadavg(), loadAtEnd: null, level1: null, level2: null };
  try {
    // ---- Level 1 ----
    const screener = await launchBrowser(VIEWPORT);
    const page = await screener.context.newPage();
    await page.addInitScript(watchPage);
    await signIn(page, `${server.url}/?mode=screener`, screenerToken);
    const plan = [];
    let previous = null;
    let plain = 0;
    for (let n = 0; ; n++) {
      const bag = await nextBagShown(page, { previousId: previous });
      if (bag === null) break;
      const kind = (await tipped(bag)) ? "tip" : plain++ % 2 === 0 ? "clear" : "suspect";
      const entry = { bag, kind };
      const decisions = await page.evaluate(() => window.unveil.screener.decisions);
      if (kind === "clear") {
        await press(page, "c");
      } else if (kind === "suspect") {
        await markMiddle(page);
        await press(page, "s");
      } else {
        await press(page, "c");
        // The reveal done: shown, and a still frame with the lens open, settled, that shows every command sent.
        await page.waitForFunction(() => {
          const u = window.unveil;
          const f = u.lastFrame;
          return u.screener.reveal.phase === "shown" && f?.lensOpen && f.still && !f.lensAnimating &&
            f.lastCommandId >= u.lastCommandId;
        }, null, { timeout: STEP_TIMEOUT_MS, polling: 10 });
        const sinceT = await page.evaluate(() => performance.now());
        await press(page, "Enter");
        await nextBagShown(page, { previousId: bag, again: true, sinceT });
        await press(page, "c");
      }
      await waitDecisions(page, decisions + 1);
      entry.doneAt = await page.evaluate(() => performance.now());
      plan.push(entry);
      previous = bag;
      process.stderr.write(`level 1: bag ${bag} (${kind}) decided, ${n + 1} of ${o.bags}\n`);
    }
    // The last bag's "next" is the empty queue's answer; its log is complete once that came.
    const log1 = await page.evaluate(() => window.__overhead);
    await screener.close();
    writeFileSync(join(root, "level1_log.json"), JSON.stringify({ plan, log: log1 }));
    const bags1 = analyse(log1, plan);
    results.level1 = { bags: bags1, summary: summary(bags1) };

    // ---- Level 2: the supervisor reviews the suspect bags ----
    const reviewer = await launchBrowser(VIEWPORT);
    const page2 = await reviewer.context.newPage();
    await page2.addInitScript(watchPage);
    await signIn(page2, `${server.url}/?mode=screener&level=2`, supervisorToken);
    const plan2 = [];
    previous = null;
    for (let n = 0; ; n++) {
      const bag = await nextBagShown(page2, { previousId: previous, level: 2 });
      if (bag === null) break;
      const kind = n % 2 === 0 ? "level-2 clear" : "level-2 confirm";
      const entry = { bag, kind };
      const decisions = await page2.evaluate(() => window.unveil.screener.decisions);
      if (kind === "level-2 clear") {
        await press(page2, "c");
      } else {
        await markMiddle(page2);
        await press(page2, "s");
      }
      await waitDecisions(page2, decisions + 1);
      entry.doneAt = await page2.evaluate(() => performance.now());
      plan2.push(entry);
      previous = bag;
      process.stderr.write(`level 2: bag ${bag} (${kind}) decided\n`);
    }
    const log2 = await page2.evaluate(() => window.__overhead);
    await reviewer.close();
    writeFileSync(join(root, "level2_log.json"), JSON.stringify({ plan: plan2, log: log2 }));
    const bags2 = analyse(log2, plan2);
    results.level2 = { bags: bags2, summary: summary(bags2) };
  } finally {
    await server.stop();
  }
  results.loadAtEnd = loadavg();
  const verify = spawnSync(unveilBinary, ["audit", "verify", "--state-dir", join(root, "state")], { encoding: "utf8" });
  assert.equal(verify.status, 0, verify.stdout + verify.stderr);
  mkdirSync(dirname(o.out), { recursive: true });
  writeFileSync(o.out, JSON.stringify(results, null, 2));
  printSummary(`Level 1: ${o.bags} bags of ${o.size}^3, --tip-rate ${o.tipRate}`, results.level1.summary);
  printSummary("Level 2: the supervisor", results.level2.summary);
  const load = (l) => l.map((v) => v.toFixed(1)).join(" ");
  console.log(`\n${results.cpus} CPUs, load average ${load(results.loadAtStart)} at the start, ${load(results.loadAtEnd)} ` +
              `at the end; every bag: ${o.out}; the audit chain verified`);
}

await main();
