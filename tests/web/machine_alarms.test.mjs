// Machine alarms in the browser (serve --machine-alarms): a packed bag with a steel blade reaches the screener with
// the server's own alarm on the blade, listed and drawn as the machine's; a clear is refused while it is open; the
// screener confirms it and decides the bag suspect, and the confirmation is in the audit trail.
import assert from "node:assert/strict";
import { rmSync } from "node:fs";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { artifactPath, browserName, missingPrerequisite } from "./support/environment.mjs";
import { screenshot, settle } from "./support/page_tools.mjs";
import { startServer } from "./support/unveil_server.mjs";

const VIEWPORT = { width: 720, height: 420 };
const skipReason = missingPrerequisite();

// 64^3 voxels of 3 mm in the packer's scale: a fabric floor and a steel blade of 150 x 24 x 6 mm lying on it.
const N = 64;
const SPACING_MM = 3;
const BLADE = { lo: [20, 80, 60], hi: [170, 104, 66] };
const FLOOR = { lo: [5, 5, 5], hi: [187, 187, 48] };
const inBox = (p, box) => p.every((v, i) => v >= box.lo[i] && v <= box.hi[i]);

function bladeBag() {
  const header = `NRRD0004\ntype: uint16\ndimension: 3\nsizes: ${N} ${N} ${N}\n` +
                 `spacings: ${SPACING_MM} ${SPACING_MM} ${SPACING_MM}\nencoding: raw\nendian: little\n` +
                 "unveil_pack_description:=a bag with a blade\n\n";
  const data = Buffer.alloc(N * N * N * 2);
  for (let z = 0; z < N; z++) {
    for (let y = 0; y < N; y++) {
      for (let x = 0; x < N; x++) {
        const p = [(x + 0.5) * SPACING_MM, (y + 0.5) * SPACING_MM, (z + 0.5) * SPACING_MM];
        const value = inBox(p, BLADE) ? 0.92 : inBox(p, FLOOR) ? 0.18 : 0;
        data.writeUInt16LE(Math.round(value * 60000), 2 * ((z * N + y) * N + x));
      }
    }
  }
  return Buffer.concat([Buffer.from(header), data]);
}

describe(`machine alarms in ${browserName}`, { skip: skipReason ?? false, timeout: 120000 }, () => {
  let server;
  let browser;

  before(async () => {
    const root = artifactPath("machine-alarms");
    rmSync(root, { recursive: true, force: true });
    // The hand-chosen weights make the lone blade an alarm (the built-in, fitted ones score a lone flat steel strip
    // below the alarm score); the flow is what this test is about.
    server = await startServer({ demoSize: 0, extraArgs: ["--state-dir", join(root, "state"), "--machine-alarms",
                                                          "--candidate-weights", "hand-chosen"] });
    browser = await launchBrowser(VIEWPORT);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  test("the blade is the machine's alarm, marked so, answered before the decision", async () => {
    const upload = await fetch(`${server.url}/api/v1/bags?format=nrrd`, {
      method: "POST",
      headers: { "Content-Type": "application/octet-stream" },
      body: bladeBag(),
    });
    const bag = await upload.json();
    assert.equal(upload.status, 201, JSON.stringify(bag));

    const problems = [];
    const page = await browser.context.newPage();
    page.on("pageerror", (error) => problems.push(`page error: ${error.message}`));
    await page.goto(`${server.url}/?mode=screener`);
    await page.waitForFunction(() => window.unveil?.screener?.bag, null, { timeout: 30000, polling: 100 });
    await page.waitForFunction((volume) => window.unveil.state?.volume === volume, `bag-${bag.id}`, { timeout: 20000 });
    await settle(page);

    // The alarm on the blade: the machine's, in the list's text and on its box.
    await page.waitForSelector("#alarm-list li[data-source='machine']", { timeout: 15000 });
    const alarms = await page.evaluate(() => window.unveil.screener.alarms.alarms);
    const centre = BLADE.lo.map((v, i) => (v + BLADE.hi[i]) / 2);
    const blade = alarms.find((a) => centre.every((v, i) => v >= a.boxMinMm[i] && v <= a.boxMaxMm[i]));
    assert.ok(blade, `an alarm holds the blade: ${JSON.stringify(alarms)}`);
    assert.equal(blade.source, "machine");
    const item = page.locator(`#alarm-list li[data-alarm='${blade.id}']`);
    assert.equal(await item.getAttribute("data-source"), "machine");
    assert.match(await item.textContent(), /^A\d+ machine: ANOMALY \(metal: /);
    await page.waitForSelector(`#mark-overlay .alarm-box[data-alarm='${blade.id}'][data-source='machine']`, { timeout: 15000 });
    assert.match(await page.locator(`#mark-overlay .alarm-box[data-alarm='${blade.id}'] text`).textContent(), /machine/);
    await screenshot(page, "machine-alarms-01-open.png");

    // C while it is open: refused; then each alarm answered, the blade's confirmed, and S decides the bag suspect.
    await page.locator("#stage").focus();
    await page.keyboard.press("c");
    await page.waitForFunction(() => /without an answer/.test(document.getElementById("stage-message").textContent), null,
                               { timeout: 15000 });
    assert.equal(await page.evaluate(() => window.unveil.screener.decisions), 0);
    for (const alarm of alarms) {
      const answer = alarm.id === blade.id ? "confirmed" : "rejected";
      await page.locator(`#alarm-list li[data-alarm='${alarm.id}'] .alarm-${answer === "confirmed" ? "confirm" : "reject"}`).click();
      await page.waitForFunction(([id, a]) => document.querySelector(`#alarm-list li[data-alarm='${id}']`)?.dataset.answer === a,
                                 [alarm.id, answer], { timeout: 15000 });
    }
    await page.locator("#stage").focus();
    await page.keyboard.press("s");
    await page.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });

    const audit = await (await fetch(`${server.url}/api/v1/audit?bag=${bag.id}&limit=1000`)).json();
    const reported = audit.records.find((r) => r.action === "alarm.reported");
    assert.equal(reported.payload.report.source, "machine");
    const confirmed = audit.records.filter((r) => r.action === "alarm.confirmed");
    assert.equal(confirmed.length, 1);
    assert.equal(confirmed[0].payload.alarm, blade.id);
    const decided = audit.records.find((r) => r.action === "bag.decided");
    assert.equal(decided?.payload?.verdict, "suspect", JSON.stringify(decided));
    assert.deepEqual(problems, []);
    await page.close();
  });
});
