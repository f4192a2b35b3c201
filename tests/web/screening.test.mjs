// End to end screening in Chromium: a scan put in the inbox is queued, the screener page takes it, a mark placed
// with shift + double-click follows the camera, S decides it suspect, and the supervisor page shows the decision.
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { mkdirSync, rmSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { artifactPath, browserName, missingPrerequisite, unveilBinary } from "./support/environment.mjs";
import { screenshot, settle, stageOrigin } from "./support/page_tools.mjs";
import { cameraFrame, projectToScreen } from "../../web/js/vec3.js";
import { startServer } from "./support/unveil_server.mjs";

const VIEWPORT = { width: 720, height: 420 };
const skipReason = missingPrerequisite();

// A 32^3 uint8 scan: empty, with a dense block in the middle that a pick at the centre of the default view hits.
function blockScan() {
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

// A screening server with a fresh state folder and inbox under the artifacts' NAME folder, and a browser.
async function startScreening(name, extraArgs = []) {
  const root = artifactPath(name);
  rmSync(root, { recursive: true, force: true });
  const stateDir = join(root, "state");
  const inbox = join(root, "inbox");
  mkdirSync(inbox, { recursive: true });
  const server = await startServer({ demoSize: 0, extraArgs: ["--state-dir", stateDir, "--inbox", inbox, ...extraArgs] });
  const browser = await launchBrowser(VIEWPORT);
  return { server, browser, stateDir, inbox };
}

// Puts a scan into the inbox as a scanner should: written under a dot name, then renamed into place.
function dropIntoInbox(inbox, name, bytes) {
  writeFileSync(join(inbox, `.${name}`), bytes);
  spawnSync("mv", [join(inbox, `.${name}`), join(inbox, name)]);
}

// The screener page on a new tab, once the queue has handed it a bag and the bag's volume shows.
async function openScreenerPage(browser, server, problems) {
  const page = await browser.context.newPage();
  page.on("pageerror", (error) => problems.push(`page error: ${error.message}`));
  await page.goto(`${server.url}/?mode=screener`);
  await page.waitForFunction(() => window.unveil?.screener?.bag, null, { timeout: 30000, polling: 100 });
  const bag = await page.evaluate(() => window.unveil.screener.bag);
  await page.waitForFunction((volume) => window.unveil.state?.volume === volume, `bag-${bag.id}`, { timeout: 20000 });
  await settle(page);
  return { page, bag };
}

describe(`screening in ${browserName}`, { skip: skipReason ?? false, timeout: 150000 }, () => {
  let server;
  let browser;
  let stateDir;
  let inbox;

  before(async () => {
    ({ server, browser, stateDir, inbox } = await startScreening("screening"));
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  test("inbox to decision: the screener marks and decides, the supervisor sees it", async () => {
    dropIntoInbox(inbox, "bag-0001.nrrd", blockScan());
    const problems = [];
    // The queue hands the bag to the screener and its volume opens by itself.
    const { page, bag } = await openScreenerPage(browser, server, problems);
    assert.equal(bag.fileName, "bag-0001.nrrd");
    assert.equal(bag.status, "assigned");
    assert.match(await page.locator("#current-bag").textContent(), /bag-0001\.nrrd/);

    // Shift + double-click on the block: a mark, drawn where it was placed.
    await page.selectOption("#mark-label", "knife");
    const origin = await stageOrigin(page);
    const size = await page.evaluate(() => window.unveil.sessionSize);
    const click = { x: origin.x + origin.width / 2, y: origin.y + origin.height / 2 };
    await page.keyboard.down("Shift");
    await page.mouse.dblclick(click.x, click.y);
    await page.keyboard.up("Shift");
    await page.waitForFunction(() => window.unveil.screener.marks.length === 1, null, { timeout: 15000 });
    assert.equal(await page.evaluate(() => window.unveil.state.view.lens ?? null), null, "a shift + double-click opens no lens");
    const mark = (await page.evaluate(() => window.unveil.screener.marks))[0];
    assert.equal(mark.label, "knife");
    const drawnAt = async () => (await page.locator("#mark-overlay .mark").getAttribute("data-px")).split(",").map(Number);
    const first = await drawnAt();
    // The mark lies on the block's surface, seen along the ray through the click: it projects back onto it.
    const sessionClick = [(size.width * (click.x - origin.x)) / origin.width, (size.height * (click.y - origin.y)) / origin.height];
    assert.ok(Math.hypot(first[0] - sessionClick[0], first[1] - sessionClick[1]) < 3, `mark drawn at ${first}, clicked ${sessionClick}`);
    await screenshot(page, "screening-01-mark.png");

    // An orbit moves the camera: the mark follows the point, not the screen.
    await page.mouse.move(click.x - 60, click.y);
    await page.mouse.down();
    await page.mouse.move(click.x + 20, click.y + 10, { steps: 6 });
    await page.mouse.up();
    await settle(page);
    const moved = await drawnAt();
    assert.ok(Math.hypot(moved[0] - first[0], moved[1] - first[1]) > 2, `the mark stayed at ${moved} after the orbit`);
    await screenshot(page, "screening-02-orbited.png");

    // S: suspect with the mark; the bag goes to level 2 and the screener waits for the next one.
    await page.locator("#stage").focus();
    await page.keyboard.press("s");
    await page.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    assert.equal(await page.evaluate(() => window.unveil.screener.bag), null);

    // The supervisor page: the queues, the decision with its mark, the audit trail.
    const supervisor = await browser.context.newPage();
    supervisor.on("pageerror", (error) => problems.push(`supervisor page error: ${error.message}`));
    await supervisor.goto(`${server.url}/supervisor.html`);
    await supervisor.waitForSelector("#decisions-table tbody tr[data-verdict='suspect']", { timeout: 15000 });
    const decision = await supervisor.locator("#decisions-table tbody tr[data-verdict='suspect']").first().textContent();
    assert.match(decision, new RegExp(`#${bag.id}`));
    assert.match(decision, /knife at \(/);
    assert.equal(await supervisor.locator("#queues-table tbody tr[data-level='2'] td").nth(1).textContent(), "1");
    await supervisor.waitForSelector("#audit-table tbody tr[data-action='bag.decided']", { timeout: 15000 });
    assert.ok(await supervisor.locator("#audit-table tbody tr[data-action='frame.still']").count() > 0,
              "the screener's still frames are in the trail");
    await screenshot(supervisor, "screening-03-supervisor.png");

    // Replay from the decision's row: each still frame of the session, rendered again, has the recorded pixels.
    await supervisor.locator(`#decisions-table button[data-replay-bag='${bag.id}']`).first().click();
    await supervisor.waitForFunction(() => {
      const summary = document.getElementById("replay-summary").dataset;
      const img = document.getElementById("replay-frame");
      return Number(summary.frames) > 0 && summary.checked === summary.frames && img.complete && img.naturalWidth > 0;
    }, null, { timeout: 60000, polling: 200 });
    const replay = await supervisor.locator("#replay-summary").evaluate((element) => ({ ...element.dataset }));
    assert.equal(replay.matched, replay.frames, await supervisor.locator("#replay-summary").textContent());
    assert.equal(await supervisor.locator("#replay-match").getAttribute("data-match"), "true");
    await screenshot(supervisor, "screening-04-replay.png");
    // A bag without a still frame by that user: said so, nothing played.
    await supervisor.fill("#replay-user", "nobody");
    await supervisor.click("#replay-form button[type='submit']");
    await supervisor.waitForFunction(() => /no recorded still frames by nobody/.test(document.getElementById("replay-summary").textContent),
                                     null, { timeout: 15000 });
    assert.deepEqual(problems, []);

    await page.close();
    await supervisor.close();
    await server.stop();
    server = null;
    const verify = spawnSync(unveilBinary, ["audit", "verify", "--state-dir", stateDir], { encoding: "utf8" });
    assert.equal(verify.status, 0, verify.stdout + verify.stderr);
    const replayed = spawnSync(unveilBinary, ["replay", "--state-dir", stateDir, "--bag", String(bag.id), "--out",
                                              artifactPath("screening-replay")], { encoding: "utf8" });
    assert.equal(replayed.status, 0, replayed.stdout + replayed.stderr);
  });
});

// A suitcase in the packer's scale, marked as packed so that threat image projection knows its materials: a
// plastic shell, a fabric floor and a ceramic screen standing across it (the server's screening test's bag). Each
// `name` gives other bytes (its description), so that the queue does not take it for a copy.
function packedBag(name) {
  const n = 112;
  const spacing = 2.5;
  const scale = 60000; // kBagValueScale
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

// Of the pixels around where `pointMm` shows (within its sphere's projected radius), the one whose pick lands
// nearest it, if within 18 mm: { px, distanceMm }, else null.
async function pixelOnThreat(page, volume, pointMm, radiusMm) {
  return page.evaluate(async ({ volume, pointMm, radiusMm }) => {
    const { cameraFrame, projectToScreen } = await import("/js/vec3.js");
    const view = window.unveil.state.view;
    const frame = cameraFrame(view.camera, view.width, view.height);
    const centre = projectToScreen(frame, pointMm);
    const edge = projectToScreen(frame, pointMm.map((v, i) => v + radiusMm * frame.right[i]));
    if (!centre || !edge) return null;
    const reach = Math.hypot(edge[0] - centre[0], edge[1] - centre[1]);
    let best = null;
    for (let dy = -0.6; dy <= 0.61; dy += 0.1) {
      for (let dx = -0.6; dx <= 0.61; dx += 0.1) {
        const px = [Math.round(centre[0] + dx * reach), Math.round(centre[1] + dy * reach)];
        if (px[0] < 0 || px[1] < 0 || px[0] >= view.width || px[1] >= view.height) continue;
        const response = await fetch("/api/v1/pick", {
          method: "POST",
          headers: { "Content-Type": "application/json" },
          body: JSON.stringify({ ...view, volume, px }),
        });
        const body = await response.json();
        if (!body.hit) continue;
        const distanceMm = Math.hypot(...body.point.map((v, i) => v - pointMm[i]));
        if (!best || distanceMm < best.distanceMm) best = { px, distanceMm };
      }
    }
    return best && best.distanceMm <= 18 ? best : null;
  }, { volume, pointMm, radiusMm });
}

// The reveal after a scored TIP decision ends with the lens open on the threat: the view turned until the threat's
// point is near the middle of the frame, the lens's target on it and wide enough for it, and its box drawn over the
// frame. Returns the tip.
async function expectRevealed(page) {
  await page.waitForFunction(() => window.unveil.screener.reveal.phase === "shown", null, { timeout: 20000 });
  await settle(page);
  const { tip, view, outline } = await page.evaluate(() => {
    const group = document.querySelector("#mark-overlay .tip-outline");
    return {
      tip: window.unveil.screener.tip,
      view: window.unveil.state.view,
      outline: group ? { edges: Number(group.dataset.edges), lines: group.querySelectorAll("line").length,
                         label: group.querySelector("text")?.textContent ?? "" } : null,
    };
  });
  assert.ok(view.lens, "the lens is open");
  const off = Math.hypot(...view.lens.target.map((v, i) => v - tip.pointMm[i]));
  assert.ok(off < 15, `the lens's target ${view.lens.target} lies ${off.toFixed(1)} mm from the threat's point ${tip.pointMm}`);
  assert.ok(view.lens.radiusPx >= 40, `lens radius ${view.lens.radiusPx}`);
  const px = projectToScreen(cameraFrame(view.camera, view.width, view.height), tip.pointMm);
  assert.ok(px && Math.abs(px[0] / view.width - 0.5) <= 0.25 && Math.abs(px[1] / view.height - 0.5) <= 0.25,
            `the threat's point shows at ${px} of ${view.width}x${view.height}, not near the middle`);
  assert.ok(outline, "the threat's outline is drawn");
  assert.ok(outline.edges >= 9 && outline.lines === outline.edges, `outline edges: ${JSON.stringify(outline)}`);
  assert.match(outline.label, /^TIP: .+ \((found|missed)\)$/);
  return tip;
}

describe(`threat image projection in ${browserName}`, { skip: skipReason ?? false, timeout: 150000 }, () => {
  let server;
  let browser;
  let inbox;

  before(async () => {
    ({ server, browser, inbox } = await startScreening("screening-tip", ["--tip-rate", "1", "--tip-seed", "5"]));
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  test("a cleared bag with a projected threat is a miss: the lens opens on the threat, then the bag comes back without it", async () => {
    dropIntoInbox(inbox, "bag-tip.nrrd", packedBag("a test bag"));
    const problems = [];
    const { page, bag } = await openScreenerPage(browser, server, problems);
    assert.equal(await page.locator("#tip-result").isVisible(), false, "the screener is not told before deciding");
    // The screener pans the bag aside first (ctrl + drag): the reveal has to bring the threat back to the middle.
    const origin = await stageOrigin(page);
    await page.keyboard.down("Control");
    await page.mouse.move(origin.x + origin.width * 0.5, origin.y + origin.height * 0.5);
    await page.mouse.down();
    for (let i = 1; i <= 10; i++) await page.mouse.move(origin.x + origin.width * (0.5 + i * 0.03), origin.y + origin.height * 0.5);
    await page.mouse.up();
    await page.keyboard.up("Control");
    await settle(page);

    // C clears it: a miss, told with what was projected and where; the view turns to it and the lens opens on it.
    await page.locator("#stage").focus();
    await page.keyboard.press("c");
    await page.waitForFunction(() => window.unveil.screener.tip, null, { timeout: 15000 });
    const tip = await expectRevealed(page);
    assert.equal(tip.hit, false);
    assert.equal(tip.centerMm.length, 3);
    assert.equal(tip.outlineMm.length, 8);
    assert.equal(tip.nearestMark, null);
    assert.match(await page.locator("#tip-result").textContent(),
                 /^Missed\. TIP: .+ was projected at \(.+\) mm.*The bag was cleared: a miss\. The same bag comes back without it/);
    assert.equal(await page.locator("#bag-clear").isDisabled(), true);
    await screenshot(page, "screening-04-tip-revealed.png");
    assert.equal(await page.evaluate(() => window.unveil.screener.decisions), 0, "a TIP score is not a decision");

    // Enter: the same bag, without the threat (nor its outline), decided for real this time.
    await page.keyboard.press("Enter");
    await page.waitForFunction(() => !window.unveil.screener.tip && window.unveil.screener.bag, null, { timeout: 15000 });
    assert.equal(await page.evaluate(() => window.unveil.screener.bag.id), bag.id);
    assert.equal(await page.locator("#mark-overlay .tip-outline").count(), 0);
    await page.waitForFunction((volume) => window.unveil.state?.volume === volume, `bag-${bag.id}`, { timeout: 20000 });
    await settle(page);
    await page.locator("#stage").focus();
    await page.keyboard.press("c");
    await page.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });

    // The supervisor's figures count the miss.
    const supervisor = await browser.context.newPage();
    supervisor.on("pageerror", (error) => problems.push(`supervisor page error: ${error.message}`));
    await supervisor.goto(`${server.url}/supervisor.html`);
    await supervisor.waitForSelector("#performance-table tbody tr", { timeout: 15000 });
    const figures = await supervisor.locator("#performance-table tbody tr").first().locator("td").allTextContents();
    assert.equal(figures[1], "1", `bags: ${figures}`);
    assert.equal(figures[6], "0 of 1", `TIP hits: ${figures}`);
    await screenshot(supervisor, "screening-05-performance.png");
    assert.deepEqual(problems, []);
    await supervisor.close();
    await page.close();
  });

  test("a mark on the projected threat is a hit: found, then the bag again without it", async () => {
    dropIntoInbox(inbox, "bag-tip-2.nrrd", packedBag("another test bag"));
    const problems = [];
    const { page, bag } = await openScreenerPage(browser, server, problems);
    const hitsBefore = await page.evaluate(async () =>
      (await (await fetch("/api/v1/stats")).json()).screeners.reduce((n, s) => n + s.tipHits, 0));
    // Where the threat went (the supervisor's trail; this server has no sign-in), and the screener's view.
    const tip = await page.evaluate(async (id) => {
      const audit = await (await fetch(`/api/v1/audit?bag=${id}&limit=1000`)).json();
      return audit.records.find((r) => r.action === "tip.projected").payload;
    }, bag.id);
    // A pixel where the threat shows through its cover, as a screener's eye finds it: the pick there lands within
    // 18 mm of the threat's point (one of its own voxels), so the mark is a hit. Where it hides from the opening
    // view, the screener turns the bag round (a 180 degree orbit) and looks from behind.
    let onThreat = await pixelOnThreat(page, `bag-${bag.id}`, tip.anchorMm, tip.radiusMm);
    if (!onThreat) {
      const origin = await stageOrigin(page);
      await page.mouse.move(origin.x + origin.width * 0.2, origin.y + origin.height * 0.5);
      await page.mouse.down();
      for (let i = 1; i <= 20; i++) await page.mouse.move(origin.x + origin.width * 0.2 + i * (180 / 0.35 / 20), origin.y + origin.height * 0.5);
      await page.mouse.up();
      await settle(page);
      onThreat = await pixelOnThreat(page, `bag-${bag.id}`, tip.anchorMm, tip.radiusMm);
    }
    assert.ok(onThreat, `no pick lands within 18 mm of the threat's point ${tip.anchorMm}`);
    const view = await page.evaluate(() => window.unveil.state.view);

    // Shift + double-click there, then S: scored as a hit, the lens opens on the threat; no decision yet.
    const origin = await stageOrigin(page);
    const click = { x: origin.x + (origin.width * (onThreat.px[0] + 0.5)) / view.width,
                    y: origin.y + (origin.height * (onThreat.px[1] + 0.5)) / view.height };
    await page.keyboard.down("Shift");
    await page.mouse.dblclick(click.x, click.y);
    await page.keyboard.up("Shift");
    await page.waitForFunction(() => window.unveil.screener.marks.length === 1, null, { timeout: 15000 });
    await page.locator("#stage").focus();
    await page.keyboard.press("s");
    await page.waitForFunction(() => window.unveil.screener.tip, null, { timeout: 15000 });
    const scored = await expectRevealed(page);
    assert.equal(scored.hit, true);
    assert.ok(scored.nearestMarkMm <= 20, `the mark lay ${scored.nearestMarkMm} mm from the threat`);
    assert.match(await page.locator("#tip-result").textContent(), /^Found\. TIP: .+ The mark lay .+ mm from it: a hit\./);
    assert.equal(await page.locator("#tip-result").getAttribute("data-hit"), "true");
    assert.equal(await page.locator("#mark-overlay .tip-outline").getAttribute("data-hit"), "true");
    await screenshot(page, "screening-06-tip-found.png");
    assert.equal(await page.evaluate(() => window.unveil.screener.decisions), 0, "a TIP score is not a decision");

    // Enter: the same bag without the threat; cleared for real. The figures count the hit.
    await page.keyboard.press("Enter");
    await page.waitForFunction(() => !window.unveil.screener.tip && window.unveil.screener.bag, null, { timeout: 15000 });
    assert.equal(await page.evaluate(() => window.unveil.screener.bag.id), bag.id);
    assert.equal(await page.evaluate(() => window.unveil.screener.marks.length), 0, "the marks of the scored round are gone");
    await page.waitForFunction((volume) => window.unveil.state?.volume === volume, `bag-${bag.id}`, { timeout: 20000 });
    await settle(page);
    await page.locator("#stage").focus();
    await page.keyboard.press("c");
    await page.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    const hitsAfter = await page.evaluate(async () =>
      (await (await fetch("/api/v1/stats")).json()).screeners.reduce((n, s) => n + s.tipHits, 0));
    assert.equal(hitsAfter, hitsBefore + 1);
    assert.deepEqual(problems, []);
    await page.close();
  });
});
