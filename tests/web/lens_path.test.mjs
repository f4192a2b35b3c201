// End-to-end test of the lens's automatic path in the web client: a lens opened through a narrow gap keeps its
// target while the camera orbits, and the Lens panel shows the path in use (headless Chromium, `unveil serve`).
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { existsSync, mkdtempSync, readFileSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { browserName, gapSceneWriter, missingPrerequisite } from "./support/environment.mjs";
import { clientState, framePixels, openClient, screenshot, settle, stageOrigin } from "./support/page_tools.mjs";
import { project } from "./support/shuriken.mjs";
import { startServer } from "./support/unveil_server.mjs";

const VIEWPORT = { width: 640, height: 420 };
const ORBIT_DEGREES_PER_PX = 0.35; // web/js/input_bindings.js
const ORBIT_STEP_DEGREES = 10;
const ORBIT_STEPS = 2;
// The lens centre is compared within this share of the lens radius.
const CENTRE_SHARE = 0.25;
const LENS_RADIUS_PX = 80;

const skipReason = missingPrerequisite() ??
  (existsSync(gapSceneWriter) ? null : `the gap scene writer at ${gapSceneWriter} (or set UNVEIL_GAP_SCENE_WRITER)`);
if (skipReason) console.log(`skipped: ${skipReason}`);

describe(`the lens path in ${browserName}`, { skip: skipReason ?? false, timeout: 240000 }, () => {
  let server;
  let browser;
  let dataDir;
  let scene;

  before(async () => {
    dataDir = mkdtempSync(join(tmpdir(), "unveil-gap-scene-"));
    const written = spawnSync(gapSceneWriter, [dataDir], { encoding: "utf8" });
    assert.equal(written.status, 0, `the gap scene writer failed: ${written.stderr}`);
    scene = JSON.parse(readFileSync(join(dataDir, "gap-scene.json"), "utf8"));
    server = await startServer({ demoSize: 0, extraArgs: ["--data-dir", dataDir] });
    browser = await launchBrowser(VIEWPORT);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
    if (dataDir) rmSync(dataDir, { recursive: true, force: true });
  });

  // A REST render (PNG, decoded by the page) of `view` on `volume`.
  const restPixels = (page, view, volume) => page.evaluate(async (body) => {
    const response = await fetch("/api/v1/render", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body),
    });
    if (!response.ok) throw new Error(`render failed: ${response.status} ${await response.text()}`);
    const bitmap = await createImageBitmap(await response.blob());
    const canvas = new OffscreenCanvas(bitmap.width, bitmap.height);
    const context = canvas.getContext("2d");
    context.drawImage(bitmap, 0, 0);
    return { width: bitmap.width, height: bitmap.height,
             data: Array.from(context.getImageData(0, 0, bitmap.width, bitmap.height).data) };
  }, { ...view, volume, format: "png" });

  // The share of the lens centre's pixels where two images of the same size differ.
  function centreDifference(a, b, lens) {
    assert.equal(a.width, b.width);
    assert.equal(a.height, b.height);
    const [cx, cy] = lens.centerPx;
    const radius = CENTRE_SHARE * lens.radiusPx;
    let pixels = 0;
    let differing = 0;
    for (let y = Math.floor(cy - radius); y <= Math.ceil(cy + radius); y++) {
      for (let x = Math.floor(cx - radius); x <= Math.ceil(cx + radius); x++) {
        if (x < 0 || y < 0 || x >= a.width || y >= a.height) continue;
        if (Math.hypot(x + 0.5 - cx, y + 0.5 - cy) > radius) continue;
        const i = (y * a.width + x) * 4;
        const d = Math.max(Math.abs(a.data[i] - b.data[i]), Math.abs(a.data[i + 1] - b.data[i + 1]),
                           Math.abs(a.data[i + 2] - b.data[i + 2]));
        pixels++;
        if (d > 24) differing++;
      }
    }
    return { pixels, share: pixels ? differing / pixels : 0 };
  }

  // The session's last frame on the page against a REST render of the same view, lens and path on the occluders
  // alone. Where the lens shows the target they differ; where an occluder fills it they are the same picture.
  async function centreAgainstOccluders(page, state, path) {
    const view = { ...state.view, lens: { ...state.view.lens, path, progress: 1 } };
    const occluders = await restPixels(page, view, "gap-scene-occluders");
    return centreDifference(await framePixels(page), occluders, view.lens);
  }

  const panelPath = (page) => page.evaluate(() => {
    const value = document.getElementById("lens-path-value");
    const warning = document.getElementById("lens-path-warning");
    return { text: value.textContent, kind: value.dataset.kind, warning: warning.hidden ? null : warning.textContent };
  });

  test("a lens opened through a gap keeps showing its target while the camera orbits", async () => {
    const { page, problems } = await openClient(browser.context, `${server.url}/?volume=gap-scene`);
    try {
      const opened = await clientState(page);
      assert.equal(opened.volume, "gap-scene");
      assert.equal((await panelPath(page)).text, "—", "no lens, no path");

      // Double-click where the target's centre projects: through the gap, onto the target.
      const { width, height, camera } = opened.view;
      const [px, py] = project(camera, width, height, scene.targetCenterMm);
      const origin = await stageOrigin(page);
      await page.mouse.dblclick(origin.x + px - 0.5, origin.y + py - 0.5);
      await page.waitForFunction(() => window.unveil.state?.view.lens && !window.unveil.state.lens.animating, null,
                                 { timeout: 15000 });
      await settle(page);
      // The lens of the lens path tests' geometry: about 30 mm across the target's depth, not the whole scene.
      await page.evaluate((radius) => {
        const slider = document.getElementById("lens-radius");
        slider.value = String(radius);
        slider.dispatchEvent(new Event("input", { bubbles: true }));
      }, LENS_RADIUS_PX);
      await settle(page);
      let state = await clientState(page);
      assert.equal(state.view.lens.radiusPx, LENS_RADIUS_PX);
      assert.equal(state.lens.path.kind, "straight");
      assert.equal(state.view.lens.path, "auto", "the automatic path is the default");
      assert.deepEqual(await panelPath(page), { text: "straight axis", kind: "straight", warning: null });
      const atPick = await centreAgainstOccluders(page, state, state.lens.path.waypoints);
      assert.ok(atPick.pixels > 50, `the lens centre covers ${atPick.pixels} pixels`);
      assert.ok(atPick.share > 0.5, `at the pick the lens centre shows the target (${atPick.share.toFixed(2)})`);
      await screenshot(page, "lens-path-01-pick.png");

      // Orbit in two steps of 10 degrees with left drags beside the lens.
      const dragPx = ORBIT_STEP_DEGREES / ORBIT_DEGREES_PER_PX;
      const kinds = [];
      for (let step = 1; step <= ORBIT_STEPS; step++) {
        // Bottom left: off the toolbar and off the lens.
        const x0 = origin.x + 20;
        const y0 = origin.y + origin.height - 20;
        await page.mouse.move(x0, y0);
        await page.mouse.down();
        for (let i = 1; i <= 8; i++) await page.mouse.move(x0 + (dragPx * i) / 8, y0);
        await page.mouse.up();
        await settle(page);
        const eyeBefore = state.view.camera.eye;
        state = await clientState(page);
        assert.notDeepEqual(state.view.camera.eye, eyeBefore, "the drag orbited the camera");
        const kind = state.lens.path.kind;
        kinds.push(kind);
        assert.ok(["straight", "through-gap", "searched"].includes(kind), `a free path at step ${step}: ${kind}`);
        const panel = await panelPath(page);
        assert.equal(panel.kind, kind, "the panel shows the path in use");
        assert.equal(panel.warning, null);
        const centre = await centreAgainstOccluders(page, state, state.lens.path.waypoints);
        assert.ok(centre.share > 0.5,
                  `after ${step * ORBIT_STEP_DEGREES} degrees (${kind}) the lens centre shows the target ` +
                  `(${centre.share.toFixed(2)} of ${centre.pixels} pixels differ from the occluders alone)`);
      }
      assert.ok(kinds.some((k) => k !== "straight"), `the path left the straight axis (${kinds.join(", ")})`);
      const last = await panelPath(page);
      assert.match(last.text, /through the gap|searched/);
      assert.match(last.text, /waypoint/);
      await screenshot(page, "lens-path-02-orbited.png");

      // The same lens on the straight axis would show the occluder: its centre is the occluders' own picture.
      const straightView = { ...state.view, lens: { ...state.view.lens, path: [], progress: 1 } };
      const straight = centreDifference(await restPixels(page, straightView, "gap-scene"),
                                        await restPixels(page, straightView, "gap-scene-occluders"), straightView.lens).share;
      assert.ok(straight < 0.2, `the straight axis shows the occluder (${straight.toFixed(2)} of the centre differs)`);
      assert.deepEqual(problems, []);
    } finally {
      await page.close();
    }
  });
});
