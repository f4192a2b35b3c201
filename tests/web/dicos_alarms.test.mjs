// DICOS end to end in the browser: a multi-frame DICOS CT and the scanner's Threat Detection Report, uploaded
// together as multipart/form-data, reach the screener with the scanner's alarm drawn on the bag and listed; a clear
// is refused while the alarm is open; the screener confirms it, decides the bag suspect (the alarm's centre is the
// mark), and the confirmation is in the audit trail, which verifies.
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { rmSync } from "node:fs";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { dicosCt, machineReport, multipartBody } from "./support/dicos.mjs";
import { artifactPath, browserName, missingPrerequisite, unveilBinary } from "./support/environment.mjs";
import { screenshot, settle } from "./support/page_tools.mjs";
import { startServer } from "./support/unveil_server.mjs";

const VIEWPORT = { width: 720, height: 420 };
const skipReason = missingPrerequisite();

describe(`scanner alarms in ${browserName}`, { skip: skipReason ?? false, timeout: 150000 }, () => {
  let server;
  let browser;
  let stateDir;

  before(async () => {
    const root = artifactPath("dicos-alarms");
    rmSync(root, { recursive: true, force: true });
    stateDir = join(root, "state");
    server = await startServer({ demoSize: 0, extraArgs: ["--state-dir", stateDir] });
    browser = await launchBrowser(VIEWPORT);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  test("a DICOS upload with its report shows the alarm, which is confirmed and recorded", async () => {
    // The block of the CT (voxels 18-30 in x and y, frames 12-20 of 4 mm) is what the scanner's report boxes.
    const { body, contentType } = multipartBody([
      ["scan.dcs", dicosCt()],
      ["scan-tdr.dcs", machineReport([{ id: 5, base: [18, 18, 12], extents: [12, 12, 8], category: "EXPLOSIVE",
                                        description: "dense organic block", probability: 0.9 }])],
    ]);
    const upload = await fetch(`${server.url}/api/v1/bags?scanner=CT-DICOS&flight=LH404`, {
      method: "POST",
      headers: { "Content-Type": contentType },
      body,
    });
    const bag = await upload.json();
    assert.equal(upload.status, 201, JSON.stringify(bag));
    assert.equal(bag.format, "dicos");

    const problems = [];
    const page = await browser.context.newPage();
    page.on("pageerror", (error) => problems.push(`page error: ${error.message}`));
    await page.goto(`${server.url}/?mode=screener`);
    await page.waitForFunction(() => window.unveil?.screener?.bag, null, { timeout: 30000, polling: 100 });
    assert.equal(await page.evaluate(() => window.unveil.screener.bag.id), bag.id);
    await page.waitForFunction((volume) => window.unveil.state?.volume === volume, `bag-${bag.id}`, { timeout: 20000 });
    await settle(page);

    // The alarm: listed with its category and probability, drawn as a box over the bag, open.
    await page.waitForSelector("#alarm-list li[data-alarm='1']", { timeout: 15000 });
    const item = page.locator("#alarm-list li[data-alarm='1']");
    assert.equal(await item.getAttribute("data-answer"), "open");
    assert.match(await item.textContent(), /EXPLOSIVE \(dense organic block\) 90 %/);
    const alarm = (await page.evaluate(() => window.unveil.screener.alarms.alarms))[0];
    assert.deepEqual(alarm.boxMinMm, [72, 72, 48]);
    assert.deepEqual(alarm.boxMaxMm, [120, 120, 80]);
    await page.waitForSelector("#mark-overlay .alarm-box[data-alarm='1']", { timeout: 15000 });
    const rect = (await page.locator("#mark-overlay .alarm-box[data-alarm='1']").getAttribute("data-rect")).split(",").map(Number);
    assert.ok(rect[2] - rect[0] > 4 && rect[3] - rect[1] > 4, `the box is drawn ${rect}`);
    await screenshot(page, "dicos-alarms-01-open.png");

    // C while the alarm is open: refused, said on screen; no decision.
    await page.locator("#stage").focus();
    await page.keyboard.press("c");
    await page.waitForFunction(() => /without an answer/.test(document.getElementById("stage-message").textContent), null,
                               { timeout: 15000 });
    assert.equal(await page.evaluate(() => window.unveil.screener.decisions), 0);

    // Confirm: answered, drawn as confirmed; S decides the bag suspect with the alarm's centre as its mark.
    await item.locator(".alarm-confirm").click();
    await page.waitForFunction(() => document.querySelector("#alarm-list li[data-alarm='1']")?.dataset.answer === "confirmed",
                               null, { timeout: 15000 });
    await page.waitForSelector("#mark-overlay .alarm-box[data-answer='confirmed']", { timeout: 15000 });
    await screenshot(page, "dicos-alarms-02-confirmed.png");
    await page.locator("#stage").focus();
    await page.keyboard.press("s");
    await page.waitForFunction(() => window.unveil.screener.decisions === 1, null, { timeout: 15000 });

    // The trail: the report's alarms, the confirmation by the screener with what was seen, the decision's mark.
    const audit = await (await fetch(`${server.url}/api/v1/audit?bag=${bag.id}&limit=1000`)).json();
    const reported = audit.records.find((r) => r.action === "alarm.reported");
    assert.ok(reported, "the report's record");
    assert.equal(reported.payload.alarms[0].pto, 5);
    const confirmed = audit.records.filter((r) => r.action === "alarm.confirmed");
    assert.equal(confirmed.length, 1);
    assert.equal(confirmed[0].payload.alarm, 1);
    assert.equal(confirmed[0].payload.level, 1);
    assert.ok(confirmed[0].payload.viewing.frames > 0, "the answer records what was seen");
    const decided = audit.records.find((r) => r.action === "bag.decided");
    assert.equal(decided.payload.verdict, "suspect");
    assert.deepEqual(decided.payload.marks[0].pointMm, [96, 96, 64]);
    assert.ok(decided.seq > confirmed[0].seq);
    assert.deepEqual(problems, []);
    await page.close();

    await server.stop();
    server = null;
    const verify = spawnSync(unveilBinary, ["audit", "verify", "--state-dir", stateDir], { encoding: "utf8" });
    assert.equal(verify.status, 0, verify.stdout + verify.stderr);
  });
});
