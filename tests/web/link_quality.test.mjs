// The link quality rule end to end: headless Chromium against a real `unveil serve` (CPU backend, demo bag), the
// page's network throttled through the Chrome DevTools Protocol while the camera orbits. An unthrottled link
// stays on full quality; a throttled one gets the slow-link preset, frames keep coming, and the still frame once
// the input stops is full size and full quality; a preset chosen by hand is sent and kept.
import assert from "node:assert/strict";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { browserName, missingPrerequisite } from "./support/environment.mjs";
import { clientState, openClient, screenshot, settle, stageOrigin } from "./support/page_tools.mjs";
import { startServer } from "./support/unveil_server.mjs";

// The panels leave a view of about 510 x 520: interactive frames of about 255 x 260 at full, 180 x 180 at
// slow-link.
const VIEWPORT = { width: 840, height: 520 };
// The presets' interactive settings (PROTOCOL.md 5.2).
const FULL = { jpegQuality: 60, scale: 0.5 };
const SLOW_LINK = { jpegQuality: 35, scale: 0.35 };
// A drag of a step every 50 ms on a 64^3 demo bag, which the CPU backend renders at about that rate here.
const ORBIT_STEP_MS = 50;
const DEMO_SIZE = 64;
// The link to test is 3 Mbit/s at 1280 x 720; this view's frames on the CPU backend come to well under that, so
// the throttle is 45 % of what the session used unthrottled (at most the 3 Mbit/s; Chromium delivers about half
// of the rate it is given): a link that cannot carry full's frames, wherever the test runs. Chromium's throttle
// holds what the link has not yet delivered inside the browser (the server's socket never fills), so frames sent
// beyond the link's rate arrive late: the test stops the drag after the switch and waits for them to drain before
// it looks at slow-link's frames.
const THROTTLE_MAX_BITS_PER_SECOND = 3e6;
const THROTTLE_SHARE = 0.45;
const DRAIN_TIMEOUT_MS = 60000;
// Moving windows the unthrottled link is judged over.
const FREE_WINDOWS = 5;
const skipReason = missingPrerequisite() ??
  (browserName !== "chromium" ? "network throttling through the Chrome DevTools Protocol (chromium only)" : null);
if (skipReason) console.log(`skipped: ${skipReason}`);

describe(`link quality in ${browserName}`, { skip: skipReason ?? false, timeout: 240000 }, () => {
  let server;
  let browser;

  before(async () => {
    server = await startServer({ demoSize: DEMO_SIZE });
    browser = await launchBrowser(VIEWPORT);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  const linkQuality = (page) => page.evaluate(() => window.unveil.linkQuality);

  // Drags the camera to and fro for `ms` (a step every ORBIT_STEP_MS, as a hand's drag), or until `until()`.
  async function orbit(page, ms, until = async () => false) {
    const origin = await stageOrigin(page);
    const y = origin.y + origin.height / 2;
    let x = origin.x + origin.width / 2;
    let dx = 3;
    await page.mouse.move(x, y);
    await page.mouse.down();
    const endAt = Date.now() + ms;
    let step = 0;
    try {
      while (Date.now() < endAt) {
        if (++step % 40 === 0) dx = -dx;
        if (step % 10 === 0 && await until()) return true;
        x += dx;
        await page.mouse.move(x, y);
        await page.waitForTimeout(ORBIT_STEP_MS);
      }
      return until();
    } finally {
      await page.mouse.up();
    }
  }

  // Frames drawn and the newest frame's header, sampled while orbiting until the rule has judged `windows` more
  // moving windows (at most `ms`).
  async function framesWhileOrbiting(page, windows, ms) {
    const before = await page.evaluate(() => window.unveil.framesDrawn);
    const judged = (await linkQuality(page)).judged;
    const seen = [];
    await orbit(page, ms, async () => {
      seen.push(await page.evaluate(() => window.unveil.lastFrame));
      return (await linkQuality(page)).judged >= judged + windows;
    });
    return { drawn: (await page.evaluate(() => window.unveil.framesDrawn)) - before, seen };
  }

  test("an unthrottled link stays on full; a throttled one gets slow-link and keeps its frames", async () => {
    const { page, problems } = await openClient(browser.context, server.url);
    const size = await page.evaluate(() => window.unveil.sessionSize);
    const cdp = await page.context().newCDPSession(page);
    await cdp.send("Network.enable");

    // Unthrottled: the frames come as fast as the server renders them, and the preset stays full.
    const freeStart = { at: Date.now(), received: (await linkQuality(page)).received };
    const free = await framesWhileOrbiting(page, FREE_WINDOWS, 30000);
    let quality = await linkQuality(page);
    const freeBitsPerSecond = (8 * (quality.received.bytes - freeStart.received.bytes)) /
      ((Date.now() - freeStart.at) / 1000);
    assert.equal(quality.mode, "auto");
    assert.equal(quality.preset, "full", `an unthrottled link stays on full (${JSON.stringify(quality.history)})`);
    assert.equal(quality.switches, 0);
    assert.ok(quality.judged >= FREE_WINDOWS, `the link was judged over ${FREE_WINDOWS} windows (${quality.judged})`);
    assert.equal(quality.last.limited, false, JSON.stringify(quality.last));
    assert.ok(free.drawn >= 10, `frames came while orbiting (${free.drawn})`);
    const moving = free.seen.filter((h) => h && h.interactive);
    assert.ok(moving.length > 0, "interactive frames were seen");
    for (const h of moving) {
      assert.equal(h.jpegQuality, FULL.jpegQuality, "full's interactive JPEG quality");
      assert.equal(h.imageWidth, Math.round(size.width * FULL.scale), "full's interactive scale");
    }
    assert.equal((await settle(page)).jpegQuality, 90);
    assert.equal((await clientState(page)).quality.preset, "full");

    // Throttled to 45 % of what the session used: within a few seconds of orbiting, slow-link.
    const bitsPerSecond = Math.min(THROTTLE_MAX_BITS_PER_SECOND, THROTTLE_SHARE * freeBitsPerSecond);
    const log = (what) => console.log(`${what} at ${((Date.now() - freeStart.at) / 1000).toFixed(1)} s`);
    log(`unthrottled ${(freeBitsPerSecond / 1e3).toFixed(0)} kbit/s, ${free.drawn} frames; throttled to ` +
        `${(bitsPerSecond / 1e3).toFixed(0)} kbit/s`);
    await cdp.send("Network.emulateNetworkConditions", {
      offline: false, latency: 0, downloadThroughput: bitsPerSecond / 8, uploadThroughput: THROTTLE_MAX_BITS_PER_SECOND / 8,
    });
    const switched = await orbit(page, 20000, async () => (await linkQuality(page)).preset === "slow-link");
    quality = await linkQuality(page);
    assert.ok(switched, `the throttled link (${(bitsPerSecond / 1e6).toFixed(2)} Mbit/s) got slow-link ` +
      `(${JSON.stringify(quality)})`);
    assert.ok(quality.last.limited, "the rule saw the link limit the frames");

    log(`slow-link (${JSON.stringify(quality.last)})`);
    // When the input stops, the still frame is full size at full quality, over the same link (after what full sent
    // beyond the link's rate: Chromium holds it).
    let still = await settle(page, { timeoutMs: DRAIN_TIMEOUT_MS });
    log("the still frame");
    assert.equal(still.jpegQuality, 90);
    assert.deepEqual([still.imageWidth, still.imageHeight], [size.width, size.height]);
    assert.equal((await clientState(page)).quality.preset, "slow-link");
    assert.match(await page.locator("#link-quality-note").textContent(), /slow link/);
    assert.equal((await linkQuality(page)).preset, "slow-link", "a still session keeps its preset");

    // Moving again, frames keep coming over the throttled link, at slow-link's scale and quality.
    const slowSeen = [];
    const slowArrived = await orbit(page, DRAIN_TIMEOUT_MS, async () => {
      const h = await page.evaluate(() => window.unveil.lastFrame);
      const fresh = !slowSeen.some((seen) => seen.frameId === h.frameId);
      if (h.interactive && fresh) slowSeen.push(h);
      return slowSeen.length >= 3;
    });
    log(`${slowSeen.length} slow-link frames`);
    assert.ok(slowArrived, `three frames arrived while moving on the throttled link (${slowSeen.length})`);
    for (const h of slowSeen) {
      assert.equal(h.jpegQuality, SLOW_LINK.jpegQuality, "slow-link's interactive JPEG quality");
      assert.equal(h.imageWidth, Math.round(size.width * SLOW_LINK.scale), "slow-link's interactive scale");
      assert.equal(h.imageHeight, Math.round(size.height * SLOW_LINK.scale), "slow-link's interactive scale");
    }
    still = await settle(page, { timeoutMs: DRAIN_TIMEOUT_MS });
    log("the second still frame");
    assert.deepEqual([still.jpegQuality, still.imageWidth, still.imageHeight], [90, size.width, size.height]);
    await screenshot(page, "link-quality-slow.png");

    // The choice by hand (the rule's own holding is link_quality_rule.test.mjs's): each preset is sent at once and
    // kept while the camera moves; auto takes over from the preset in use.
    await cdp.send("Network.emulateNetworkConditions", {
      offline: false, latency: 0, downloadThroughput: -1, uploadThroughput: -1,
    });
    await page.selectOption("#link-quality", "full");
    await page.waitForFunction(() => window.unveil.state?.quality.preset === "full", null,
                               { timeout: DRAIN_TIMEOUT_MS });
    await orbit(page, 2000);
    assert.deepEqual([(await linkQuality(page)).mode, (await linkQuality(page)).preset], ["full", "full"]);
    await page.selectOption("#link-quality", "slow-link");
    await page.waitForFunction(() => window.unveil.state?.quality.preset === "slow-link", null, { timeout: 15000 });
    await orbit(page, 2000);
    assert.equal((await linkQuality(page)).preset, "slow-link", "a link that could carry full does not undo the choice");
    assert.match(await page.locator("#figure-link").textContent(), /Mbit\/s/);
    await page.selectOption("#link-quality", "auto");
    assert.deepEqual([(await linkQuality(page)).mode, (await linkQuality(page)).preset], ["auto", "slow-link"]);
    assert.deepEqual(problems, []);
    await page.close();
  });
});
