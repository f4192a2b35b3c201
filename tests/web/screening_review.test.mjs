// A screening team in Chromium, a screener and a supervisor signed in with their own tokens: a level-1 suspect is
// reviewed at level 2 with the screener's marks on the bag and confirmed there; a screener cannot switch away from
// the bag they hold, nor clear it from a view that never showed it; bags open with the luggage palette of their
// calibration, framed, with their scan's metadata, a chosen preset is kept for the next bag, and an empty queue
// leaves an empty view; the supervisor page's link opens the suspect bag clicked, or says why it cannot be had.
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { mkdirSync, rmSync } from "node:fs";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { artifactPath, browserName, missingPrerequisite, unveilBinary } from "./support/environment.mjs";
import { framePixels, meanBrightness, screenshot, settle, stageOrigin } from "./support/page_tools.mjs";
import { cameraFrame, projectToScreen } from "../../web/js/vec3.js";
import { startServer } from "./support/unveil_server.mjs";

const VIEWPORT = { width: 760, height: 460 };
const skipReason = missingPrerequisite();

// A suitcase in the packer's scale (marked as packed, so that its calibration is known) lying in a scan twice its
// size: a plastic shell, a fabric floor and a steel bar in the middle, where a pick at the centre of the view lands.
// `tag` goes into one corner voxel, far below anything shown, so that each bag is a scan of its own (the server
// refuses a byte-identical one).
function packedBag(tag) {
  const n = 96;
  const spacing = 4;
  const scale = 60000; // kBagValueScale
  const header = `NRRD0004\ntype: uint16\ndimension: 3\nsizes: ${n} ${n} ${n}\nspacings: ${spacing} ${spacing} ${spacing}\n` +
                 "encoding: raw\nendian: little\nunveil_pack_description:=a suitcase in a scan tunnel\n\n";
  const data = Buffer.alloc(n * n * n * 2);
  const inBox = (p, lo, hi) => p.every((v, i) => v >= lo[i] && v <= hi[i]);
  const outer = [[60, 80, 40], [260, 240, 160]];
  const inner = [[66, 86, 46], [254, 234, 154]];
  for (let z = 0; z < n; z++) {
    for (let y = 0; y < n; y++) {
      for (let x = 0; x < n; x++) {
        const p = [(x + 0.5) * spacing, (y + 0.5) * spacing, (z + 0.5) * spacing];
        let value = 0;
        if (inBox(p, ...outer) && !inBox(p, ...inner)) value = 0.33;
        if (inBox(p, inner[0], [254, 234, 70])) value = 0.18;
        if (inBox(p, [120, 140, 80], [200, 180, 120])) value = 0.92;
        data.writeUInt16LE(Math.round(value * scale), 2 * ((z * n + y) * n + x));
      }
    }
  }
  data.writeUInt16LE(tag, 0);
  return Buffer.concat([Buffer.from(header), data]);
}

function newToken(tokensFile, user, role) {
  const made = spawnSync(unveilBinary, ["token", "new", "--user", user, "--role", role, "--tokens-file", tokensFile],
                         { encoding: "utf8" });
  assert.equal(made.status, 0, made.stderr);
  return made.stdout.trim();
}

async function api(server, token, path, { method = "GET", body, headers = {} } = {}) {
  const response = await fetch(new URL(`/api/v1${path}`, server.url), {
    method, body, headers: { Authorization: `Bearer ${token}`, ...headers },
  });
  const json = await response.json().catch(() => null);
  assert.ok(response.ok, `${method} ${path}: ${response.status} ${JSON.stringify(json)}`);
  return json;
}

// A bag uploaded as a scanner's system would, with its scanner, flight and time of scan.
let bagsUploaded = 0;
function uploadBag(server, token, { scanner, flight, scanTime }) {
  const query = new URLSearchParams({ format: "nrrd", scanner, flight, scanTime });
  return api(server, token, `/bags?${query}`, {
    method: "POST", body: packedBag(++bagsUploaded), headers: { "Content-Type": "application/octet-stream" },
  });
}

// Signs `browser` in with `token` on the client's form; its pages share the session cookie from then on.
async function signIn(browser, server, token) {
  const page = await browser.context.newPage();
  await page.goto(server.url);
  await page.waitForSelector("#sign-in-dialog:not([hidden])", { timeout: 15000 });
  await page.fill("#sign-in-token", token);
  await page.click("#sign-in-form button[type=submit]");
  await page.waitForFunction(() => window.unveil, null, { timeout: 15000 });
  await page.close();
}

async function signedInPage(browser, server, path, problems) {
  const page = await browser.context.newPage();
  page.on("pageerror", (error) => problems.push(`page error: ${error.message}`));
  await page.goto(`${server.url}${path}`);
  return page;
}

// Waits until the screener page holds a bag and shows its volume in a still frame.
async function waitForBag(page, { level = 1 } = {}) {
  await page.waitForFunction((level) => window.unveil?.screener?.bag?.level === level, level, { timeout: 30000, polling: 100 });
  const bag = await page.evaluate(() => window.unveil.screener.bag);
  await page.waitForFunction((volume) => window.unveil.state?.volume === volume, `bag-${bag.id}`, { timeout: 20000 });
  await settle(page);
  return bag;
}

// Shift + double-click at the centre of the view with `label`: a mark on what lies there.
async function markCentre(page, label) {
  await page.selectOption("#mark-label", label);
  const origin = await stageOrigin(page);
  const before = await page.evaluate(() => window.unveil.screener.marks.length);
  await page.keyboard.down("Shift");
  await page.mouse.dblclick(origin.x + origin.width / 2, origin.y + origin.height / 2);
  await page.keyboard.up("Shift");
  await page.waitForFunction((n) => window.unveil.screener.marks.length === n + 1, before, { timeout: 15000 });
  return (await page.evaluate(() => window.unveil.screener.marks)).at(-1);
}

async function press(page, key) {
  await page.locator("#stage").focus();
  await page.keyboard.press(key);
}

describe(`a screening team in ${browserName}`, { skip: skipReason ?? false, timeout: 240000 }, () => {
  let server;
  let screenerBrowser;
  let supervisorBrowser;
  let screenerToken;
  let supervisorToken;

  before(async () => {
    const root = artifactPath("screening-review");
    rmSync(root, { recursive: true, force: true });
    mkdirSync(root, { recursive: true });
    const tokensFile = join(root, "tokens.json");
    screenerToken = newToken(tokensFile, "sam", "screener");
    supervisorToken = newToken(tokensFile, "pat", "supervisor");
    server = await startServer({
      demoSize: 32,
      extraArgs: ["--auth", "tokens", "--tokens-file", tokensFile, "--state-dir", join(root, "state")],
    });
    screenerBrowser = await launchBrowser(VIEWPORT);
    supervisorBrowser = await launchBrowser(VIEWPORT);
    await signIn(screenerBrowser, server, screenerToken);
    await signIn(supervisorBrowser, server, supervisorToken);
  });

  after(async () => {
    await screenerBrowser?.close();
    await supervisorBrowser?.close();
    await server?.stop();
  });

  test("a level-1 suspect goes to level 2 and is confirmed there with the marks visible", async () => {
    const problems = [];
    const uploaded = await uploadBag(server, supervisorToken, { scanner: "CT-3", flight: "LH123", scanTime: "2026-12-14T09:30:00Z" });
    const screener = await signedInPage(screenerBrowser, server, "/?mode=screener", problems);
    const bag = await waitForBag(screener);
    assert.equal(bag.id, uploaded.id);
    const mark = await markCentre(screener, "knife");
    await press(screener, "s");
    await screener.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    await screener.close();

    // The supervisor page links the suspect bag to the level-2 view.
    const supervisor = await signedInPage(supervisorBrowser, server, "/supervisor.html", problems);
    const link = supervisor.locator(`#decisions-table a[data-review-bag='${bag.id}']`);
    await link.waitFor({ timeout: 15000 });
    await link.click();
    await supervisor.waitForURL(/mode=screener&level=2/, { timeout: 15000 });
    const review = await waitForBag(supervisor, { level: 2 });
    assert.equal(review.id, bag.id);
    assert.equal(await supervisor.locator("#screening-heading").textContent(), "Level 2 review");

    // The screener's mark on the bag, with its label and who placed it, where its point projects.
    await supervisor.waitForFunction(() => window.unveil.screener.review?.marks.length === 1, null, { timeout: 15000 });
    const earlier = (await supervisor.evaluate(() => window.unveil.screener.review.marks))[0];
    assert.deepEqual(earlier.pointMm, mark.pointMm);
    assert.equal(earlier.label, "knife");
    assert.equal(earlier.user, "sam");
    assert.match(await supervisor.locator("#review-summary").textContent(), /Level 1: sam \(screener\) decided suspect/);
    const drawn = supervisor.locator("#mark-overlay .earlier-mark");
    assert.equal(await drawn.count(), 1);
    assert.match(await drawn.locator("text").textContent(), /knife · sam/);
    const view = await supervisor.evaluate(() => window.unveil.state.view);
    const expected = projectToScreen(cameraFrame(view.camera, view.width, view.height), earlier.pointMm);
    const at = (await drawn.getAttribute("data-px")).split(",").map(Number);
    assert.ok(Math.hypot(at[0] - expected[0], at[1] - expected[1]) < 1, `drawn at ${at}, projects to ${expected}`);
    assert.ok(at[0] > 0 && at[0] < view.width && at[1] > 0 && at[1] < view.height, `the mark at ${at} is off the view`);
    assert.match(await supervisor.locator("#bag-metadata").textContent(), /Scanner CT-3 · flight LH123 · scanned 2026-12-14 09:30 UTC/);
    await screenshot(supervisor, "review-01-level1-marks.png");

    // One click on the mark opens the lens on it.
    const origin = await stageOrigin(supervisor);
    await supervisor.mouse.click(origin.x + (origin.width * at[0]) / view.width, origin.y + (origin.height * at[1]) / view.height);
    await supervisor.waitForFunction(() => window.unveil.state?.view.lens?.target, null, { timeout: 15000 });
    await settle(supervisor);
    const lens = await supervisor.evaluate(() => window.unveil.state.view.lens);
    const off = Math.hypot(...lens.target.map((v, i) => v - earlier.pointMm[i]));
    assert.ok(off < 6, `the lens's target ${lens.target} is ${off.toFixed(1)} mm from the mark`);
    await screenshot(supervisor, "review-02-lens-on-mark.png");

    // Confirmed with a mark of the supervisor's own: S.
    await press(supervisor, "Escape");
    await markCentre(supervisor, "gun");
    await press(supervisor, "s");
    await supervisor.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });

    // Both decisions stay in the record: the screener's verdict and marks as given, and the confirmation.
    const history = await api(server, supervisorToken, `/bags/${bag.id}`);
    assert.equal(history.bag.status, "decided");
    assert.equal(history.bag.finalVerdict, "suspect");
    const [first, second] = history.decisions.sort((a, b) => a.level - b.level);
    assert.equal(first.level, 1);
    assert.equal(first.user, "sam");
    assert.equal(first.verdict, "suspect");
    assert.deepEqual(first.marks.map((m) => [m.label, m.pointMm]), [["knife", mark.pointMm]]);
    assert.equal(second.level, 2);
    assert.equal(second.user, "pat");
    assert.equal(second.verdict, "suspect");
    assert.deepEqual(second.marks.map((m) => m.label), ["gun"]);

    // The level-2 queue is empty now: the view is too.
    await supervisor.waitForFunction(() => window.unveil.state === null && !window.unveil.screener.bag, null, { timeout: 15000 });
    assert.equal(await supervisor.locator("#mark-overlay .earlier-mark").count(), 0);
    assert.deepEqual(problems, []);
    await supervisor.close();
  });

  test("a screener who switches away cannot clear the held bag", async () => {
    const problems = [];
    const uploaded = await uploadBag(server, supervisorToken, { scanner: "CT-1", flight: "BA9", scanTime: "2026-12-14T10:00:00Z" });
    const page = await signedInPage(screenerBrowser, server, "/?mode=screener", problems);
    const bag = await waitForBag(page);
    assert.equal(bag.id, uploaded.id);

    // The volume picker offers the demo bag; the server keeps the held bag on screen and the page says so.
    await page.selectOption("#volume-select", "demo-bag");
    await page.waitForFunction(() => window.unveil.screener.status, null, { timeout: 15000 });
    assert.match(await page.locator("#screening-status").textContent(), new RegExp(`You hold bag #${bag.id}: it stays on screen`));
    assert.equal(await page.locator("#volume-select").inputValue(), `bag-${bag.id}`);
    // No frame of anything else came: the last one drawn still shows the bag's view, answering no newer command.
    await page.waitForTimeout(500);
    assert.equal(await page.evaluate(() => window.unveil.state.volume), `bag-${bag.id}`);
    assert.equal(await page.evaluate(() => new URL(location.href).searchParams.get("volume")), null);
    await screenshot(page, "review-03-switch-refused.png");

    // A second view of the same screener that never shows the bag (its open held back on the way): C there is
    // refused, said on screen, and the bag stays held and undecided.
    const away = await screenerBrowser.context.newPage();
    away.on("pageerror", (error) => problems.push(`second page error: ${error.message}`));
    await away.routeWebSocket(/\/api\/v1\/session/, (ws) => {
      const toServer = ws.connectToServer();
      ws.onMessage((message) => {
        if (typeof message === "string" && JSON.parse(message).type === "open") return;
        toServer.send(message);
      });
    });
    await away.goto(`${server.url}/?mode=screener`);
    await away.waitForFunction((id) => window.unveil?.screener?.bag?.id === id, bag.id, { timeout: 30000 });
    await press(away, "c");
    await away.waitForFunction(() => window.unveil.screener.status, null, { timeout: 15000 });
    assert.match(await away.locator("#screening-status").textContent(),
                 new RegExp(`Not decided: bag #${bag.id} has not been shown in this view yet`));
    assert.equal(await away.evaluate(() => window.unveil.screener.decisions), 0);
    await screenshot(away, "review-04-not-seen.png");
    const held = await api(server, screenerToken, "/bags?status=assigned");
    assert.ok(held.bags.some((b) => b.id === bag.id && b.holder.user === "sam"), JSON.stringify(held.bags));
    await away.close();

    // The view that shows it decides it; the record says what was seen.
    await press(page, "c");
    await page.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    const history = await api(server, supervisorToken, `/bags/${bag.id}`);
    assert.equal(history.bag.finalVerdict, "clear");
    const decided = history.audit.find((r) => r.action === "bag.decided");
    assert.ok(decided.payload.viewing.frames > 0, JSON.stringify(decided.payload));
    assert.deepEqual(problems, []);
    await page.close();
  });

  test("luggage defaults: the palette and frame of the scan, a chosen preset kept, metadata shown, an empty queue clears", async () => {
    const problems = [];
    const first = await uploadBag(server, supervisorToken, { scanner: "CT-7", flight: "AF1680", scanTime: "2026-12-14T11:05:00Z" });
    const second = await uploadBag(server, supervisorToken, { scanner: "CT-8", flight: "KL1002", scanTime: "2026-12-14T11:06:00Z" });
    const page = await signedInPage(screenerBrowser, server, "/?mode=screener", problems);
    const bag = await waitForBag(page);
    assert.equal(bag.id, first.id);

    // The luggage palette of the scan's calibration (the packer's scale), named so in the editor.
    const details = await api(server, screenerToken, `/volumes/bag-${bag.id}`);
    assert.equal(details.calibration.kind, "packed");
    const state = await page.evaluate(() => window.unveil.state);
    assert.deepEqual(state.view.transferFunction, details.calibration.transferFunction);
    assert.equal(await page.locator("#tf-panel-context select").inputValue(), "luggage");
    // A camera that fills the frame with the suitcase, not with the scan around it.
    const box = details.framedBoxMm;
    assert.ok(box.max[0] - box.min[0] < 0.8 * details.extentMm[0], `framed ${JSON.stringify(box)}`);
    const frame = cameraFrame(state.view.camera, state.view.width, state.view.height);
    let largest = 0;
    for (let i = 0; i < 8; i++) {
      const corner = [0, 1, 2].map((k) => ((i >> k) & 1 ? box.max[k] : box.min[k]));
      const [x, y] = projectToScreen(frame, corner);
      largest = Math.max(largest, Math.abs(2 * x / state.view.width - 1), Math.abs(2 * y / state.view.height - 1));
    }
    assert.ok(largest > 0.9 && largest < 1, `the suitcase's box reaches ${largest.toFixed(3)} of the frame`);
    // The panels name this bag, and its scan.
    assert.equal(await page.locator("#volume-select").inputValue(), `bag-${bag.id}`);
    assert.match(await page.locator("#volume-details").textContent(), /calibration: packed bag/);
    assert.equal(await page.locator("#bag-metadata").textContent(), "Scanner CT-7 · flight AF1680 · scanned 2026-12-14 11:05 UTC");
    await screenshot(page, "review-05-luggage-default.png");

    // The screener picks grayscale; the next bag opens with it.
    await page.selectOption("#tf-panel-context select", "grayscale");
    await page.waitForFunction(() => window.unveil.state.view.transferFunction.preset === "grayscale", null, { timeout: 15000 });
    await press(page, "c");
    await page.waitForFunction((id) => window.unveil.screener.bag?.id === id, second.id, { timeout: 20000 });
    await page.waitForFunction((volume) => window.unveil.state?.volume === volume &&
                                 window.unveil.state.view.transferFunction.preset === "grayscale",
                               `bag-${second.id}`, { timeout: 20000 });
    await settle(page);
    assert.equal(await page.locator("#volume-select").inputValue(), `bag-${second.id}`);
    await page.waitForFunction((id) => !document.getElementById("volume-details").textContent.includes("—") &&
                                 document.getElementById("volume-select").value === `bag-${id}`, second.id);
    assert.equal(await page.locator("#bag-metadata").textContent(), "Scanner CT-8 · flight KL1002 · scanned 2026-12-14 11:06 UTC");
    assert.match(await page.locator("#current-bag").textContent(), new RegExp(`#${second.id} `));

    // The last bag cleared: nothing left on screen.
    await press(page, "c");
    await page.waitForFunction(() => window.unveil.screener.decisions === 2 && !window.unveil.screener.bag &&
                                 window.unveil.state === null, null, { timeout: 20000 });
    await page.waitForTimeout(300);
    assert.equal(meanBrightness(await framePixels(page)), 0, "the last bag's picture is gone");
    assert.equal(await page.locator("#bag-metadata").textContent(), "–");
    assert.equal(await page.locator("#volume-details").textContent(), "—");
    assert.match(await page.locator("#current-bag").textContent(), /none/);
    await screenshot(page, "review-06-empty-queue.png");
    assert.deepEqual(problems, []);
    await page.close();
  });

  test("the supervisor page's link opens the suspect bag clicked, and says so when a bag cannot be had", async () => {
    const problems = [];
    const first = await uploadBag(server, supervisorToken, { scanner: "CT-2", flight: "OS77", scanTime: "2026-12-14T12:00:00Z" });
    const second = await uploadBag(server, supervisorToken, { scanner: "CT-2", flight: "OS78", scanTime: "2026-12-14T12:01:00Z" });
    // The screener sends both to level 2, the first with a knife, the second with a liquid.
    const screener = await signedInPage(screenerBrowser, server, "/?mode=screener", problems);
    assert.equal((await waitForBag(screener)).id, first.id);
    await markCentre(screener, "knife");
    await press(screener, "s");
    await screener.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    assert.equal((await waitForBag(screener)).id, second.id);
    await markCentre(screener, "liquid");
    await press(screener, "s");
    await screener.waitForFunction(() => window.unveil.screener.decisions === 2, null, { timeout: 15000 });
    await screener.close();

    // Both are linked; the supervisor clicks the second, and the view opens exactly that one, though the first has
    // waited longer.
    const supervisor = await signedInPage(supervisorBrowser, server, "/supervisor.html", problems);
    const firstLink = supervisor.locator(`#decisions-table a[data-review-bag='${first.id}']`);
    const secondLink = supervisor.locator(`#decisions-table a[data-review-bag='${second.id}']`);
    await firstLink.waitFor({ timeout: 15000 });
    await secondLink.waitFor({ timeout: 15000 });
    assert.match(await secondLink.getAttribute("href"), new RegExp(`[?&]bag=${second.id}$`));
    await secondLink.click();
    await supervisor.waitForURL(/mode=screener&level=2/, { timeout: 15000 });
    const review = await waitForBag(supervisor, { level: 2 });
    assert.equal(review.id, second.id);
    await supervisor.waitForFunction(() => window.unveil.screener.review?.marks.length === 1, null, { timeout: 15000 });
    assert.equal((await supervisor.evaluate(() => window.unveil.screener.review.marks))[0].label, "liquid");
    const held = await api(server, supervisorToken, "/bags?status=assigned");
    assert.deepEqual(held.bags.map((b) => [b.id, b.holder.user]), [[second.id, "pat"]]);
    // The link is followed once: the address forgets the bag, so that a reload goes on with the queue.
    assert.equal(await supervisor.evaluate(() => new URL(location.href).searchParams.get("bag")), null);
    const assigned = (await api(server, supervisorToken, `/bags/${second.id}`)).audit.filter((r) => r.action === "bag.assigned");
    assert.equal(assigned.at(-1).payload.byId, true);
    await screenshot(supervisor, "review-07-linked-bag.png");

    // Confirmed; the queue's next (the first) comes by itself.
    await markCentre(supervisor, "liquid");
    await press(supervisor, "s");
    await supervisor.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    assert.equal((await waitForBag(supervisor, { level: 2 })).id, first.id);
    await supervisor.close();

    // A link to a bag decided meanwhile: said on screen, and the next bag offered, not taken unasked.
    const stale = await signedInPage(supervisorBrowser, server, `/?mode=screener&level=2&bag=${second.id}`, problems);
    await stale.waitForFunction(() => window.unveil?.screener?.offersNext, null, { timeout: 30000 });
    assert.match(await stale.locator("#screening-status").textContent(),
                 new RegExp(`Bag #${second.id} cannot be reviewed: it is decided already`));
    assert.equal(await stale.evaluate(() => window.unveil.screener.bag), null);
    assert.equal(await stale.evaluate(() => window.unveil.screener.wantedBag), null);
    await screenshot(stale, "review-08-linked-bag-decided.png");
    await stale.click("#bag-take-next");
    assert.equal((await waitForBag(stale, { level: 2 })).id, first.id);
    assert.equal(await stale.locator("#bag-take-next").isHidden(), true);
    assert.equal(await stale.locator("#screening-status").isHidden(), true);
    await press(stale, "c");
    await stale.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });
    assert.equal((await api(server, supervisorToken, `/bags/${first.id}`)).bag.finalVerdict, "clear");
    assert.deepEqual(problems, []);
    await stale.close();
  });
});
