// End-to-end tests of the web client: headless Chromium against a real `unveil serve` (CPU backend, demo bag).
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { startProxy } from "./support/dropping_proxy.mjs";
import { artifactPath, browserName, missingPrerequisite } from "./support/environment.mjs";
import {
  clientState, framePixels, meanBrightness, meanDifference, openClient, screenshot, settle, stageOrigin,
  stateAfterInput,
} from "./support/page_tools.mjs";
import { isOnShuriken, shurikenPixel } from "./support/shuriken.mjs";
import { startServer } from "./support/unveil_server.mjs";

// Small, so that the CPU backend renders quickly; the panels leave the view 360 x 420 pixels.
const VIEWPORT = { width: 640, height: 420 };
const skipReason = missingPrerequisite();
if (skipReason) console.log(`skipped: ${skipReason}`);

describe(`web client in ${browserName}`, { skip: skipReason ?? false, timeout: 150000 }, () => {
  let server;
  let browser;
  const openPages = [];

  before(async () => {
    server = await startServer();
    browser = await launchBrowser(VIEWPORT);
  });

  after(async () => {
    for (const page of openPages) await page.close().catch(() => {});
    await browser?.close();
    await server?.stop();
  });

  async function open(url = server.url) {
    const client = await openClient(browser.context, url);
    openPages.push(client.page);
    return client;
  }

  // Double-clicks on the shuriken and waits until the lens has opened (and, with `still`, its still frame).
  async function openLensOnShuriken(page, { still = true } = {}) {
    const state = await clientState(page);
    const target = await shurikenPixel(server.url, state);
    const origin = await stageOrigin(page);
    // The pointer at whole pixel x means the pixel's centre, x + 0.5 (browsers round pointer positions).
    await page.mouse.dblclick(origin.x + target.px[0] - 0.5, origin.y + target.px[1] - 0.5);
    await page.waitForFunction(() => window.unveil.state?.view.lens && !window.unveil.state.lens.animating, null,
                               { timeout: 15000 });
    if (still) await settle(page);
    return target;
  }

  test("the page loads, fills the window and shows frames", async () => {
    const { page, problems } = await open();
    const frame = await page.evaluate(() => window.unveil.lastFrame);
    const size = await page.evaluate(() => window.unveil.sessionSize);
    const stage = await stageOrigin(page);
    assert.equal(size.width, Math.round(stage.width), "the session is as wide as the view");
    assert.equal(size.height, Math.round(stage.height), "the session is as tall as the view");
    assert.equal(stage.height, VIEWPORT.height, "the view takes the window's height");
    assert.deepEqual([frame.viewWidth, frame.viewHeight], [size.width, size.height]);
    assert.ok(frame.still && frame.jpegQuality === 90, "a full-quality still frame follows the first one");
    const pixels = await framePixels(page);
    assert.ok(meanBrightness(pixels) > 5, "the frame shows the bag, not a black canvas");
    const volumeOption = await page.locator("#volume-select option").first().textContent();
    assert.match(volumeOption, /demo-bag.*128×128×128/);
    await page.waitForFunction(() => document.getElementById("figure-quality").textContent === "90");
    await screenshot(page, "01-loaded.png");

    // The session follows the window's size.
    await page.setViewportSize({ width: 600, height: 380 });
    await page.waitForFunction(() => window.unveil.state?.view.height === 380, null, { timeout: 10000 });
    const resized = await settle(page);
    assert.equal(resized.viewHeight, 380);
    assert.equal(resized.viewWidth, Math.round((await stageOrigin(page)).width));
    await screenshot(page, "02-resized.png");
    await page.setViewportSize(VIEWPORT);
    assert.deepEqual(problems, []);
  });

  test("a left drag orbits the camera and changes the frame", async () => {
    const { page, problems } = await open();
    const before = await framePixels(page);
    const eyeBefore = (await clientState(page)).view.camera.eye;
    const origin = await stageOrigin(page);
    await page.mouse.move(origin.x + 200, origin.y + 300);
    await page.mouse.down();
    for (let i = 1; i <= 10; i++) await page.mouse.move(origin.x + 200 + i * 8, origin.y + 300 + i * 2);
    await page.mouse.up();
    await settle(page);
    const eyeAfter = (await clientState(page)).view.camera.eye;
    assert.notDeepEqual(eyeAfter, eyeBefore, "the camera moved");
    const diff = meanDifference(before, await framePixels(page));
    assert.ok(diff.changedFraction > 0.05, `the frame changed (${(diff.changedFraction * 100).toFixed(1)} % of pixels)`);
    await screenshot(page, "03-orbited.png");

    // Ctrl + left drag pans: eye and centre move together.
    const centreBefore = (await clientState(page)).view.camera.center;
    await page.keyboard.down("Control");
    await page.mouse.move(origin.x + 150, origin.y + 200);
    await page.mouse.down();
    await page.mouse.move(origin.x + 190, origin.y + 220, { steps: 5 });
    await page.mouse.up();
    await page.keyboard.up("Control");
    const panned = (await stateAfterInput(page)).view.camera.center;
    assert.notDeepEqual(panned, centreBefore, "the camera panned");

    // So does a middle drag.
    await page.mouse.move(origin.x + 150, origin.y + 200);
    await page.mouse.down({ button: "middle" });
    await page.mouse.move(origin.x + 120, origin.y + 190, { steps: 4 });
    await page.mouse.up({ button: "middle" });
    assert.notDeepEqual((await stateAfterInput(page)).view.camera.center, panned, "a middle drag pans");

    // The wheel outside a lens zooms.
    const distance = (c) => Math.hypot(...c.eye.map((e, i) => e - c.center[i]));
    const before2 = distance((await clientState(page)).view.camera);
    await page.mouse.move(origin.x + 100, origin.y + 100);
    await page.mouse.wheel(0, -200);
    assert.ok(distance((await stateAfterInput(page)).view.camera) < before2 - 1, "the wheel zoomed in");
    assert.deepEqual(problems, []);
  });

  test("a double-click on the shuriken opens the lens: pixels change inside, not outside", async () => {
    const { page, problems } = await open();
    const before = await framePixels(page);
    const target = await openLensOnShuriken(page);
    const state = await clientState(page);
    const lens = state.view.lens;
    assert.ok(lens, "the state has a lens");
    assert.ok(Math.hypot(lens.centerPx[0] - target.px[0], lens.centerPx[1] - target.px[1]) < 1, "centred on the click");
    assert.ok(Math.hypot(...lens.target.map((c, i) => c - target.point[i])) < 1, "its target is the picked point");
    assert.ok(isOnShuriken(lens.target), "the target is on the shuriken");
    const after = await framePixels(page);
    const [cx, cy] = lens.centerPx;
    const r = lens.radiusPx;
    const inside = meanDifference(before, after, (x, y) => Math.hypot(x + 0.5 - cx, y + 0.5 - cy) < 0.8 * r);
    // JPEG blocks (16 px with chroma subsampling) that touch the lens may change a little: keep a margin.
    const outside = meanDifference(before, after, (x, y) => Math.hypot(x + 0.5 - cx, y + 0.5 - cy) > r + 32);
    assert.ok(inside.mean > 8, `the lens changed its inside (mean difference ${inside.mean.toFixed(2)})`);
    assert.ok(outside.mean < 0.5, `the outside stayed as it was (mean difference ${outside.mean.toFixed(3)})`);
    assert.ok(outside.changedFraction < 0.002, `few pixels changed outside (${outside.changedFraction})`);

    // The outline is drawn over the frame at the lens's place and size.
    const outline = await page.evaluate(() => {
      const c = document.getElementById("lens-outline");
      return { cx: Number(c.getAttribute("cx")), cy: Number(c.getAttribute("cy")), r: Number(c.getAttribute("r")) };
    });
    assert.ok(Math.abs(outline.cx - cx) < 0.5 && Math.abs(outline.cy - cy) < 0.5 && Math.abs(outline.r - r) < 0.5);
    await screenshot(page, "04-lens-open.png");

    // A separate transfer function inside the lens: the inside changes again, the outside does not.
    await page.click("#tf-tab-focus");
    await page.check("#focus-tf-enabled");
    await page.selectOption("#tf-panel-focus select", "grayscale");
    // The server keeps the lens's function as the preset it was chosen as, like the view's own.
    await page.waitForFunction(
      () => window.unveil.state.view.lens?.focusTransferFunction?.preset === "grayscale", null, { timeout: 10000 });
    await settle(page);
    const focused = await framePixels(page);
    const focusInside = meanDifference(after, focused, (x, y) => Math.hypot(x + 0.5 - cx, y + 0.5 - cy) < 0.8 * r);
    const focusOutside = meanDifference(after, focused, (x, y) => Math.hypot(x + 0.5 - cx, y + 0.5 - cy) > r + 32);
    assert.ok(focusInside.mean > 3, `the focus function changed the inside (${focusInside.mean.toFixed(2)})`);
    assert.ok(focusOutside.mean < 0.5, `and not the outside (${focusOutside.mean.toFixed(3)})`);
    await screenshot(page, "05-lens-focus-tf.png");

    // "See through inside the lens": the context's colours at 30 % of their opacity, inside the lens only.
    await page.click("#focus-tf-see-through");
    await page.waitForFunction(() => Array.isArray(window.unveil.state.view.lens?.focusTransferFunction?.points),
      null, { timeout: 10000 });
    const { sent, context } = await page.evaluate(async () => {
      const presets = await import("/js/transfer_function_presets.js");
      return { sent: window.unveil.state.view.lens.focusTransferFunction.points,
               context: presets.pointsOf(window.unveil.state.view.transferFunction) };
    });
    assert.equal(sent.length, context.length);
    sent.forEach((p, i) => {
      assert.ok(Math.abs(p.value - context[i].value) < 1e-3, `point ${i} keeps its value`);
      for (let k = 0; k < 3; k++) assert.ok(Math.abs(p.rgba[k] - context[i].rgba[k]) < 1e-3, `point ${i} keeps its colour`);
      assert.ok(Math.abs(p.rgba[3] - 0.3 * context[i].rgba[3]) < 1e-3, `point ${i}: opacity ${p.rgba[3]} is 0.3 of ${context[i].rgba[3]}`);
    });
    await settle(page);
    const seeThrough = await framePixels(page);
    const throughInside = meanDifference(focused, seeThrough, (x, y) => Math.hypot(x + 0.5 - cx, y + 0.5 - cy) < 0.8 * r);
    const throughOutside = meanDifference(focused, seeThrough, (x, y) => Math.hypot(x + 0.5 - cx, y + 0.5 - cy) > r + 32);
    assert.ok(throughInside.mean > 3, `seeing through changed the inside (${throughInside.mean.toFixed(2)})`);
    assert.ok(throughOutside.mean < 0.5, `and not the outside (${throughOutside.mean.toFixed(3)})`);
    assert.deepEqual(problems, []);
  });

  test("lens bindings: wheel inside for the radius, Shift and Alt wheels, right drag, keys, Esc closes", async () => {
    const { page, problems } = await open();
    await openLensOnShuriken(page, { still: false });
    const origin = await stageOrigin(page);
    let lens = (await clientState(page)).view.lens;
    const radius0 = lens.radiusPx;
    const at = (p) => [origin.x + p[0], origin.y + p[1]];

    // The wheel inside the lens: the outline grows in the same task as the event, before any reply can arrive.
    const [x, y] = at(lens.centerPx);
    const grown = await page.evaluate(([clientX, clientY]) => {
      const outline = document.getElementById("lens-outline");
      const before = Number(outline.getAttribute("r"));
      document.getElementById("stage").dispatchEvent(new WheelEvent("wheel", {
        deltaY: -100, clientX, clientY, bubbles: true, cancelable: true }));
      return { before, after: Number(outline.getAttribute("r")) };
    }, [x, y]);
    assert.equal(grown.before, radius0);
    assert.equal(grown.after, radius0 + 12, "the outline grew at once, by one notch of 12 px");
    await page.mouse.move(x, y);
    await page.mouse.wheel(0, -200);
    await page.waitForFunction((r) => window.unveil.state.view.lens.radiusPx >= r + 36, radius0, { timeout: 10000 });
    lens = (await stateAfterInput(page)).view.lens;
    assert.equal(lens.radiusPx, radius0 + 36, "three notches of 12 px");
    const outlineRadius = await page.evaluate(() => Number(document.getElementById("lens-outline").getAttribute("r")));
    assert.ok(Math.abs(lens.radiusPx - outlineRadius) < 0.5, "the outline and the state agree");
    await screenshot(page, "06-lens-radius.png");

    // Shift + wheel: attraction; Alt + wheel: field of view.
    await page.keyboard.down("Shift");
    await page.mouse.wheel(0, 200);
    await page.keyboard.up("Shift");
    await page.waitForFunction(() => window.unveil.state.view.lens.attraction < 1, null, { timeout: 10000 });
    const fov0 = (await clientState(page)).view.lens.fovDegrees;
    await page.keyboard.down("Alt");
    await page.mouse.wheel(0, -200);
    await page.keyboard.up("Alt");
    await page.waitForFunction((f) => window.unveil.state.view.lens.fovDegrees !== f, fov0, { timeout: 10000 });

    // Right drag: local rotation of the rays.
    await page.mouse.move(...at([lens.centerPx[0] - 40, lens.centerPx[1]]));
    await page.mouse.down({ button: "right" });
    await page.mouse.move(...at([lens.centerPx[0] + 20, lens.centerPx[1] - 20]), { steps: 6 });
    await page.mouse.up({ button: "right" });
    await page.waitForFunction(() => window.unveil.state.view.lens.yawDegrees !== 0, null, { timeout: 10000 });

    // Arrow keys and Page Up move the focal point.
    const target0 = (await clientState(page)).view.lens.target;
    await page.locator("#stage").focus();
    await page.keyboard.press("ArrowRight");
    await page.keyboard.press("PageUp");
    await page.waitForFunction((t) => {
      const now = window.unveil.state.view.lens.target;
      return now.some((c, i) => Math.abs(c - t[i]) > 1);
    }, target0, { timeout: 10000 });
    await stateAfterInput(page);
    await screenshot(page, "07-lens-steered.png");

    // The panel mirrors the state.
    const sliders = await page.evaluate(() => ({
      radius: Number(document.getElementById("lens-radius").value),
      attraction: Number(document.getElementById("lens-attraction").value),
    }));
    const steered = (await clientState(page)).view.lens;
    assert.equal(sliders.radius, Math.round(steered.radiusPx));
    assert.ok(Math.abs(sliders.attraction - steered.attraction) < 0.011);

    // Every lens setting has a control of its own, usable from the keyboard.
    await page.locator("#lens-attraction").focus();
    await page.keyboard.press("Home");
    await page.waitForFunction(() => window.unveil.state.view.lens.attraction === 0, null, { timeout: 10000 });
    await page.locator("#lens-fov-auto").check();
    await page.waitForFunction(() => window.unveil.state.lens.fovAuto, null, { timeout: 10000 });

    // Esc closes the lens: the outline goes at once, the state follows.
    await page.locator("#stage").focus();
    await page.keyboard.press("Escape");
    assert.equal(await page.evaluate(() => document.getElementById("lens-overlay").dataset.lens), "none");
    await page.waitForFunction(() => !window.unveil.state.view.lens && !window.unveil.state.lens.animating, null,
                               { timeout: 10000 });
    await page.waitForFunction(() => !window.unveil.lastFrame.lensOpen, null, { timeout: 10000 });
    await screenshot(page, "08-lens-closed.png");
    assert.deepEqual(problems, []);
  });

  test("touch: one finger orbits, two fingers pinch, a double tap opens the lens", {
    skip: browserName !== "chromium" && "touches are sent through the Chrome DevTools Protocol",
  }, async () => {
    const { page, problems } = await open();
    const cdp = await page.context().newCDPSession(page);
    await cdp.send("Emulation.setTouchEmulationEnabled", { enabled: true, maxTouchPoints: 5 });
    const touch = (type, points) => cdp.send("Input.dispatchTouchEvent", {
      type, touchPoints: points.map(([x, y], id) => ({ x, y, id })) });
    const origin = await stageOrigin(page);
    const at = (x, y) => [origin.x + x, origin.y + y];

    const eye0 = (await clientState(page)).view.camera.eye;
    await touch("touchStart", [at(150, 200)]);
    for (let i = 1; i <= 6; i++) await touch("touchMove", [at(150 + i * 6, 200)]);
    await touch("touchEnd", []);
    const orbited = (await stateAfterInput(page)).view.camera;
    assert.notDeepEqual(orbited.eye, eye0, "one finger orbits");

    const distance = (c) => Math.hypot(...c.eye.map((e, i) => e - c.center[i]));
    await touch("touchStart", [at(150, 200), at(250, 200)]);
    for (let i = 1; i <= 6; i++) await touch("touchMove", [at(150 - i * 8, 200 + i), at(250 + i * 8, 200 + i)]);
    await touch("touchEnd", []);
    const pinched = (await stateAfterInput(page)).view.camera;
    assert.ok(distance(pinched) < distance(orbited) * 0.8, "spreading two fingers zooms in");
    assert.notDeepEqual(pinched.center, orbited.center, "moving both fingers pans");
    await settle(page);

    const target = await shurikenPixel(server.url, await clientState(page)).catch(() => null);
    const [x, y] = target ? target.px : [origin.width / 2, origin.height / 2];
    for (let tap = 0; tap < 2; tap++) {
      await touch("touchStart", [at(x, y)]);
      await touch("touchEnd", []);
    }
    const placed = await (await page.waitForFunction(() => window.unveil.lens?.centerPx, null, { timeout: 5000 }))
      .jsonValue();
    assert.ok(Math.hypot(placed[0] - x, placed[1] - y) < 2, "the double tap placed the lens under the finger");
    await screenshot(page, "09-touch.png");
    assert.deepEqual(problems, []);
  });

  test("the transfer-function editor changes the image", async () => {
    const { page, problems } = await open();
    const before = await framePixels(page);
    await page.selectOption("#tf-panel-context select", "grayscale");
    await page.waitForFunction(() => window.unveil.state.view.transferFunction.preset === "grayscale", null,
                               { timeout: 10000 });
    await settle(page);
    const grey = await framePixels(page);
    assert.ok(meanDifference(before, grey).mean > 3, "the preset changed the image");
    await screenshot(page, "10-tf-grayscale.png");

    // Drag the upper control point of the grayscale ramp down: the image gets darker and more transparent.
    const canvas = await page.locator("#tf-panel-context canvas").boundingBox();
    const topRight = { x: canvas.x + canvas.width - 1, y: canvas.y + (1 - Math.sqrt(0.5)) * (canvas.height - 8) };
    await page.mouse.move(topRight.x, topRight.y);
    await page.mouse.down();
    await page.mouse.move(canvas.x + canvas.width * 0.9, canvas.y + canvas.height * 0.8, { steps: 6 });
    await page.mouse.up();
    await page.waitForFunction(() => Array.isArray(window.unveil.state.view.transferFunction.points), null,
                               { timeout: 10000 });
    await settle(page);
    const points = (await clientState(page)).view.transferFunction.points;
    assert.equal(points.length, 2, "the point was dragged, not added");
    assert.ok(points[1].rgba[3] < 0.1 && points[1].value < 0.95, `the point moved: ${JSON.stringify(points[1])}`);
    const edited = await framePixels(page);
    const change = meanDifference(grey, edited);
    assert.ok(change.mean > 3, `the edited function changed the image (${change.mean.toFixed(2)})`);
    await screenshot(page, "11-tf-edited.png");
    assert.deepEqual(problems, []);
  });

  test("a dropped connection reconnects and restores the view and the lens", async () => {
    const proxy = await startProxy(server.port);
    try {
      const { page, problems } = await open(proxy.url);
      const origin = await stageOrigin(page);
      await openLensOnShuriken(page, { still: false });
      // An orbit with the lens open: the lens follows its target.
      await page.mouse.move(origin.x + 100, origin.y + 300);
      await page.mouse.down();
      await page.mouse.move(origin.x + 115, origin.y + 303, { steps: 3 });
      await page.mouse.up();
      await page.selectOption("#tf-panel-context select", "ct-bone");
      const saved = await stateAfterInput(page);
      assert.ok(saved.view.lens);

      assert.ok(proxy.dropAll() >= 1, "the proxy had the session's connection");
      await page.waitForFunction(() => !window.unveil.connected, null, { timeout: 5000 });
      await screenshot(page, "12-connection-dropped.png");
      await page.waitForFunction(() => window.unveil.connected && window.unveil.connections >= 2, null,
                                 { timeout: 15000 });
      await page.waitForFunction(() => window.unveil.state?.view.lens && !window.unveil.restoring, null,
                                 { timeout: 15000 });
      await settle(page);
      const restored = await clientState(page);
      assert.deepEqual(restored.view.camera, saved.view.camera, "the camera is back");
      assert.deepEqual(restored.view.transferFunction, saved.view.transferFunction);
      const a = restored.view.lens;
      const b = saved.view.lens;
      assert.ok(Math.hypot(a.centerPx[0] - b.centerPx[0], a.centerPx[1] - b.centerPx[1]) < 1, "the lens is in place");
      assert.equal(a.radiusPx, b.radiusPx);
      assert.ok(Math.hypot(...a.target.map((c, i) => c - b.target[i])) < 1, "on the same target");
      await screenshot(page, "13-reconnected.png");
      // The browsers report the cut connection in the console; nothing else may go wrong.
      assert.deepEqual(problems.filter((p) => !/WebSocket|ERR_CONNECTION|ws:\/\//.test(p)), []);
    } finally {
      await proxy.close();
    }
  });

  test("help overlay, labels on every control, visible focus, screenshot download", async () => {
    const { page, problems } = await open();
    await page.locator("#stage").focus();
    await page.keyboard.press("?");
    await page.waitForFunction(() => document.getElementById("help-dialog").open);
    const rows = await page.locator("#help-dialog tbody tr").count();
    assert.ok(rows >= 14, "every binding is listed");
    await screenshot(page, "14-help.png");
    await page.keyboard.press("Escape");
    await page.waitForFunction(() => !document.getElementById("help-dialog").open);

    // The shading toggle.
    await page.locator("#shading-enabled").uncheck();
    await page.waitForFunction(() => window.unveil.state.view.shading.enabled === false, null, { timeout: 10000 });

    const unlabelled = await page.evaluate(() => {
      const missing = [];
      for (const element of document.querySelectorAll("input, select, button, canvas[tabindex]")) {
        const named = element.labels?.length || element.getAttribute("aria-label") ||
          element.getAttribute("aria-labelledby") || (element.tagName === "BUTTON" && element.textContent.trim());
        if (!named) missing.push(element.outerHTML.slice(0, 80));
      }
      return missing;
    });
    assert.deepEqual(unlabelled, [], "every control has a label");

    // Keyboard focus shows a ring.
    await page.locator("#help-button").focus();
    await page.keyboard.press("Shift+Tab");
    await page.keyboard.press("Tab");
    const ring = await page.evaluate(() => {
      const style = getComputedStyle(document.activeElement);
      return { id: document.activeElement.id, outline: style.outlineStyle, width: parseFloat(style.outlineWidth) };
    });
    assert.equal(ring.id, "help-button");
    assert.ok(ring.outline !== "none" && ring.width >= 2, `focus ring: ${JSON.stringify(ring)}`);

    if (browserName === "firefox") {
      // Playwright does not report downloads from Firefox over WebDriver BiDi: check that the file was offered.
      await page.click("#screenshot-button");
      await page.waitForFunction(() => /^Saved unveil-demo-bag-.*\.png/.test(
        document.getElementById("stage-message").textContent), null, { timeout: 20000 });
      assert.deepEqual(problems, []);
      return;
    }
    const [download] = await Promise.all([page.waitForEvent("download"), page.click("#screenshot-button")]);
    const file = artifactPath("15-screenshot-download.png");
    await download.saveAs(file);
    const png = readFileSync(file);
    assert.equal(png.subarray(1, 4).toString(), "PNG");
    const size = await page.evaluate(() => window.unveil.sessionSize);
    assert.deepEqual([png.readUInt32BE(16), png.readUInt32BE(20)], [size.width, size.height], "full size");
    assert.match(download.suggestedFilename(), /^unveil-demo-bag-.*\.png$/);
    assert.deepEqual(problems, []);
  });
});
