// The candidate tour in the screener mode: a packed bag with a steel blade hidden behind a ceramic plate is listed
// with its candidates, N and Shift + N open the lens on each in turn with its box drawn, M marks the blade, X skips
// the next one, and S's decision carries the blade's mark; a scan without a calibration shows no tour.
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { mkdirSync, rmSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { artifactPath, browserName, missingPrerequisite } from "./support/environment.mjs";
import { screenshot, settle } from "./support/page_tools.mjs";
import { cameraFrame, projectToScreen } from "../../web/js/vec3.js";
import { startServer } from "./support/unveil_server.mjs";

const VIEWPORT = { width: 720, height: 420 };
const skipReason = missingPrerequisite();

// The bag: 112^3 voxels of 2.5 mm in the packer's scale (kBagValueScale), a fabric floor, a ceramic plate standing on
// it, a bottle of liquid before the plate, and a steel blade behind it, hidden from the opening view (which looks
// from -y, above and to the right). No shell: the lens's path comes round the plate through free space.
const N = 112;
const SPACING_MM = 2.5;
const EXTENT_MM = N * SPACING_MM;
const BLADE = { lo: [80, 150, 110], hi: [200, 157.5, 135] };
const BOTTLE = { lo: [30, 30, 75], hi: [80, 80, 165] };
const PLATE = { lo: [60, 98, 80], hi: [220, 108, 190] };

const inBox = (p, box, marginMm = 0) => p.every((v, i) => v >= box.lo[i] - marginMm && v <= box.hi[i] + marginMm);
const distance = (a, b) => Math.hypot(...a.map((v, i) => v - b[i]));

function tourBag() {
  const scale = 60000;
  const header = `NRRD0004\ntype: uint16\ndimension: 3\nsizes: ${N} ${N} ${N}\n` +
                 `spacings: ${SPACING_MM} ${SPACING_MM} ${SPACING_MM}\nencoding: raw\nendian: little\n` +
                 "unveil_pack_description:=a bag for the candidate tour\n\n";
  const data = Buffer.alloc(N * N * N * 2);
  const floor = { lo: [5, 5, 5], hi: [EXTENT_MM - 5, EXTENT_MM - 5, 0.25 * EXTENT_MM] };
  for (let z = 0; z < N; z++) {
    for (let y = 0; y < N; y++) {
      for (let x = 0; x < N; x++) {
        const p = [(x + 0.5) * SPACING_MM, (y + 0.5) * SPACING_MM, (z + 0.5) * SPACING_MM];
        let value = 0;
        if (inBox(p, floor)) value = 0.18; // fabric
        if (inBox(p, PLATE)) value = 0.55; // ceramic
        if (inBox(p, BOTTLE)) value = 0.28; // liquid
        if (inBox(p, BLADE)) value = 0.92; // metal
        data.writeUInt16LE(Math.round(value * scale), 2 * ((z * N + y) * N + x));
      }
    }
  }
  return Buffer.concat([Buffer.from(header), data]);
}

// A 32^3 uint8 scan without a calibration: a dense block in the middle.
function plainScan() {
  const n = 32;
  const header = `NRRD0004\ntype: uint8\ndimension: 3\nsizes: ${n} ${n} ${n}\nspacings: 4 4 4\nencoding: raw\n\n`;
  const data = Buffer.alloc(n * n * n);
  for (let z = 10; z < 22; z++) {
    for (let y = 10; y < 22; y++) {
      for (let x = 10; x < 22; x++) data[(z * n + y) * n + x] = 220;
    }
  }
  return Buffer.concat([Buffer.from(header), data]);
}

// Puts a scan into the inbox as a scanner should: written under a dot name, then renamed into place.
function dropIntoInbox(inbox, name, bytes) {
  writeFileSync(join(inbox, `.${name}`), bytes);
  spawnSync("mv", [join(inbox, `.${name}`), join(inbox, name)]);
}

// The page's session commands as sent, by type (recordCommands, before the page's scripts run).
function recordCommands() {
  const send = WebSocket.prototype.send;
  window.sentCommands = [];
  WebSocket.prototype.send = function (data) {
    try {
      if (typeof data === "string") window.sentCommands.push(JSON.parse(data).type);
    } catch {
      // not JSON: not a command
    }
    return send.call(this, data);
  };
}
const tourCommandsSent = (page) =>
  page.evaluate(() => window.sentCommands.filter((type) => type === "lens.candidate" || type === "bag.candidate"));

async function waitForBagShown(page, timeoutMs = 30000) {
  await page.waitForFunction(() => window.unveil?.screener?.bag && window.unveil.state?.volume === window.unveil.screener.volume,
                             null, { timeout: timeoutMs, polling: 100 });
  return page.evaluate(() => window.unveil.screener.bag);
}

// After a step: the lens open on `candidate` (its target the candidate's anchor) and the candidate's box drawn,
// every corner where the view's camera projects it.
async function expectShown(page, candidate) {
  await page.waitForFunction(({ index, anchorMm }) => {
    const target = window.unveil.state?.view.lens?.target;
    return window.unveil.tour.current?.index === index && target &&
      Math.hypot(...target.map((v, i) => v - anchorMm[i])) < 0.01;
  }, { index: candidate.index, anchorMm: candidate.anchorMm }, { timeout: 15000, polling: 50 }).catch(() => {});
  const { view, outline } = await page.evaluate(() => {
    const group = document.querySelector("#candidate-overlay .candidate-outline");
    return {
      view: window.unveil.state.view,
      outline: group ? {
        index: Number(group.dataset.index),
        edges: Number(group.dataset.edges),
        label: group.querySelector("text")?.textContent ?? "",
        ends: [...group.querySelectorAll("line")].flatMap((l) => [[Number(l.getAttribute("x1")), Number(l.getAttribute("y1"))],
                                                                  [Number(l.getAttribute("x2")), Number(l.getAttribute("y2"))]]),
      } : null,
    };
  });
  assert.equal(await page.evaluate(() => window.unveil.tour.current?.index), candidate.index, "the tour shows another candidate");
  assert.ok(view.lens, `no lens open on candidate ${candidate.index}`);
  const off = distance(view.lens.target, candidate.anchorMm);
  assert.ok(off < 0.01, `the lens's target ${view.lens.target} is not candidate ${candidate.index}'s anchor ${candidate.anchorMm}`);
  assert.ok(outline, `candidate ${candidate.index}'s box is not drawn`);
  assert.equal(outline.index, candidate.index);
  assert.equal(outline.edges, 12, "the box lies before the eye: all its edges are drawn");
  assert.equal(outline.ends.length, 24);
  assert.equal(outline.label, `${candidate.index} ${candidate.class}`);
  const frame = cameraFrame(view.camera, view.width, view.height);
  const corners = candidate.outlineMm.map((corner) => projectToScreen(frame, corner));
  for (const end of outline.ends) {
    const nearest = Math.min(...corners.map((c) => Math.hypot(c[0] - end[0], c[1] - end[1])));
    assert.ok(nearest < 0.05, `an edge ends at ${end}, ${nearest.toFixed(2)} px from every corner's projection`);
  }
}

describe(`candidate tour in ${browserName}`, { skip: skipReason ?? false, timeout: 120000 }, () => {
  let server;
  let browser;
  let inbox;
  let page;
  const problems = [];

  before(async () => {
    const root = artifactPath("candidate-tour");
    rmSync(root, { recursive: true, force: true });
    inbox = join(root, "inbox");
    mkdirSync(inbox, { recursive: true });
    // No candidate is offered as a machine alarm (none scores 1): the tour alone, without alarms to answer first.
    server = await startServer({ demoSize: 0, extraArgs: ["--state-dir", join(root, "state"), "--inbox", inbox,
                                                          "--candidate-alarm-score", "1"] });
    browser = await launchBrowser(VIEWPORT);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  test("N and Shift + N open the lens on each candidate with its box; M marks the hidden blade, and the decision carries it", async () => {
    dropIntoInbox(inbox, "bag-tour.nrrd", tourBag());
    page = await browser.context.newPage();
    page.on("pageerror", (error) => problems.push(`page error: ${error.message}`));
    await page.addInitScript(recordCommands);
    await page.goto(`${server.url}/?mode=screener`);
    const bag = await waitForBagShown(page);
    await page.waitForFunction(() => !["none", "asking"].includes(window.unveil.tour.status), null, { timeout: 20000 });
    const tour = await page.evaluate(() => window.unveil.tour);
    assert.equal(tour.status, "ready", `the tour is ${tour.status}: ${tour.note}`);
    assert.equal(tour.volume, `bag-${bag.id}`);
    const candidates = tour.candidates;
    assert.ok(candidates.length >= 2, `candidates: ${JSON.stringify(candidates.map((c) => c.class))}`);
    assert.deepEqual(candidates.map((c) => c.index), candidates.map((_, i) => i + 1), "listed best first, numbered from 1");
    const blade = candidates.find((c) => c.class === "metal" && inBox(c.anchorMm, BLADE, SPACING_MM));
    assert.ok(blade, `no metal candidate on the blade: ${JSON.stringify(candidates.map((c) => [c.class, c.anchorMm]))}`);
    // Hidden: the pick where the blade's anchor shows lands on the plate before it.
    const seen = await page.evaluate(async ({ volume, anchorMm }) => {
      const { cameraFrame, projectToScreen } = await import("/js/vec3.js");
      const view = window.unveil.state.view;
      const px = projectToScreen(cameraFrame(view.camera, view.width, view.height), anchorMm);
      const response = await fetch("/api/v1/pick", { method: "POST", headers: { "Content-Type": "application/json" },
                                                   body: JSON.stringify({ ...view, volume, px }) });
      return response.json();
    }, { volume: tour.volume, anchorMm: blade.anchorMm });
    assert.ok(seen.hit && inBox(seen.point, PLATE, SPACING_MM), `the blade's anchor shows ${JSON.stringify(seen)}, not the plate`);

    // The panel lists each with its class, score, size and why; nothing is drawn before the first step.
    assert.equal(await page.locator("#candidate-panel").isVisible(), true);
    const items = await page.locator("#candidate-list li").allTextContents();
    assert.equal(items.length, candidates.length);
    candidates.forEach((c, i) => {
      assert.ok(items[i].startsWith(`${c.index} ${c.class} ${Math.round(c.score * 100)} %`), `listed as "${items[i]}"`);
      assert.match(items[i], /mm long/);
      assert.ok(c.why && items[i].includes(c.why), `"${items[i]}" lacks why: ${c.why}`);
    });
    assert.equal(await page.locator("#candidate-overlay .candidate-outline").count(), 0);
    assert.match(await page.locator("#help-dialog").textContent(), /Candidate tour/);

    // N while a control takes keys (a quality slider) is the control's: nothing is sent.
    await page.locator("#quality-still").focus();
    await page.keyboard.press("n");
    await page.waitForTimeout(300);
    assert.deepEqual(await tourCommandsSent(page), [], "N in a slider sent a tour command");
    assert.equal(await page.evaluate(() => window.unveil.tour.current), null);

    // N, N, Shift + N: candidates 1, 2, 1.
    await page.locator("#stage").focus();
    for (const [key, index] of [["n", 1], ["n", 2], ["Shift+N", 1]]) {
      await page.keyboard.press(key);
      await expectShown(page, candidates[index - 1]);
    }
    const shown = new Set([1, 2]);
    const following = (index) => (index === candidates.length ? 1 : index + 1);
    // On to the blade (N after the last wraps to 1), then M marks it.
    for (let at = 1; at !== blade.index;) {
      await page.keyboard.press("n");
      at = following(at);
      await expectShown(page, candidates[at - 1]);
      shown.add(at);
    }
    await settle(page);
    await page.locator("#candidate-panel").scrollIntoViewIfNeeded();
    await screenshot(page, "candidate-tour-01-blade.png");
    await page.keyboard.press("m");
    await page.waitForFunction(() => window.unveil.screener.marks.length === 1, null, { timeout: 15000 });
    const mark = (await page.evaluate(() => window.unveil.screener.marks))[0];
    assert.ok(distance(mark.pointMm, blade.anchorMm) < 0.01, `the mark ${mark.pointMm} is not at the blade's anchor`);
    assert.equal(mark.candidate, blade.index);
    assert.equal(await page.locator("#mark-count").textContent(), "1");
    assert.equal(await page.locator("#mark-overlay .mark").count(), 1, "the mark is drawn with the others");
    assert.equal(await page.locator(`#candidate-list li[data-index='${blade.index}']`).getAttribute("data-outcome"), "marked");
    // M again on the same candidate adds nothing.
    await page.keyboard.press("m");
    await page.waitForTimeout(300);
    assert.equal(await page.evaluate(() => window.unveil.screener.marks.length), 1);

    // N to the one after, X skips it and goes on.
    const skipped = following(blade.index);
    await page.keyboard.press("n");
    await expectShown(page, candidates[skipped - 1]);
    shown.add(skipped);
    await page.keyboard.press("x");
    await expectShown(page, candidates[following(skipped) - 1]);
    await page.waitForFunction((index) => document.querySelector(`#candidate-list li[data-index='${index}']`)?.dataset.outcome === "skipped",
                               skipped, { timeout: 15000 });
    assert.equal(await page.locator(`#candidate-list li[data-index='${blade.index}']`).getAttribute("data-outcome"), "marked");

    // S: suspect, with the tour's mark.
    await page.locator("#stage").focus();
    await page.keyboard.press("s");
    await page.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    const history = await page.evaluate(async (id) => (await (await fetch(`/api/v1/bags/${id}`)).json()), bag.id);
    const decision = history.decisions.find((d) => d.verdict === "suspect");
    assert.ok(decision, JSON.stringify(history.decisions));
    assert.ok(decision.marks.some((m) => distance(m.pointMm, blade.anchorMm) < 0.01),
              `the decision's marks ${JSON.stringify(decision.marks)} lack the blade's`);

    // The trail has the tour: what was shown, marked and skipped.
    const records = await page.evaluate(async (id) =>
      (await (await fetch(`/api/v1/audit?bag=${id}&limit=1000`)).json()).records, bag.id);
    const of = (action) => records.filter((r) => r.action === action).map((r) => r.payload);
    const shownIndices = new Set(of("candidate.shown").map((p) => p.index));
    for (const index of shown) assert.ok(shownIndices.has(index), `candidate ${index} shown without a record`);
    assert.deepEqual(of("candidate.marked").map((p) => p.index), [blade.index]);
    assert.deepEqual(of("candidate.skipped").map((p) => p.index), [skipped]);
    const stats = await page.evaluate(async () => (await (await fetch("/api/v1/stats")).json()).screeners);
    assert.ok(stats.some((s) => s.candidatesShown >= shown.size), `stats: ${JSON.stringify(stats)}`);
    assert.deepEqual(problems, []);
  });

  test("a scan without a calibration has no tour: the panel stays hidden and N does nothing", async () => {
    assert.ok(page, "the first test opened the screener page");
    dropIntoInbox(inbox, "bag-plain.nrrd", plainScan());
    await page.waitForFunction(() => window.unveil.screener.bag?.fileName === "bag-plain.nrrd", null, { timeout: 30000 });
    await waitForBagShown(page);
    await page.waitForFunction(() => window.unveil.tour.status === "unavailable", null, { timeout: 20000 });
    assert.match(await page.evaluate(() => window.unveil.tour.note), /--material-scale/);
    assert.equal(await page.locator("#candidate-panel").isVisible(), false);
    const before = (await tourCommandsSent(page)).length;
    await page.locator("#stage").focus();
    await page.keyboard.press("n");
    await page.waitForTimeout(300);
    assert.equal((await tourCommandsSent(page)).length, before, "N sent a tour command without a tour");
    assert.equal(await page.locator("#candidate-overlay .candidate-outline").count(), 0);
    assert.deepEqual(problems, []);
    await page.close();
  });
});
