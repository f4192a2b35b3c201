// What the tests do with the client's page: wait for frames and states, read the frame's pixels, take screenshots.
import { artifactPath } from "./environment.mjs";

export async function openClient(context, url, { timeoutMs = 20000 } = {}) {
  const page = await context.newPage();
  const problems = [];
  page.on("pageerror", (error) => problems.push(`page error: ${error.message}`));
  page.on("console", (message) => {
    if (message.type() === "error") problems.push(`console error: ${message.text()}`);
  });
  await page.goto(url);
  await waitForStill(page, 0, { timeoutMs });
  return { page, problems };
}

// Waits until the newest frame drawn is a still frame (full size, input settled, no lens animation) that
// shows every command up to `commandId`.
export async function waitForStill(page, commandId, { timeoutMs = 20000 } = {}) {
  await page.waitForFunction(
    (id) => {
      const frame = window.unveil?.lastFrame;
      return Boolean(frame && frame.still && !frame.lensAnimating && frame.lastCommandId >= id &&
                     window.unveil.state && window.unveil.state.id >= id && !window.unveil.restoring);
    },
    commandId,
    { timeout: timeoutMs, polling: 50 },
  );
  return page.evaluate(() => window.unveil.lastFrame);
}

export const lastCommandId = (page) => page.evaluate(() => window.unveil.lastCommandId);
export const clientState = (page) => page.evaluate(() => window.unveil.state);

// Waits for the batched inputs to go out, then for the state that has applied them all.
export async function stateAfterInput(page, { timeoutMs = 15000 } = {}) {
  await page.waitForTimeout(40);
  const id = await lastCommandId(page);
  await page.waitForFunction((i) => window.unveil.state?.id >= i && !window.unveil.restoring, id,
                             { timeout: timeoutMs, polling: 50 });
  return clientState(page);
}

// Waits for the batched inputs to go out, then for the still frame that shows them.
export async function settle(page, options) {
  await page.waitForTimeout(60);
  return waitForStill(page, await lastCommandId(page), options);
}

// The frame canvas's pixels (RGBA, session size) as a Buffer with its size.
export async function framePixels(page) {
  const { width, height, base64 } = await page.evaluate(() => {
    const canvas = document.getElementById("frame");
    const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
    let binary = "";
    const chunk = 0x8000;
    for (let i = 0; i < data.length; i += chunk) binary += String.fromCharCode(...data.subarray(i, i + chunk));
    return { width: canvas.width, height: canvas.height, base64: btoa(binary) };
  });
  return { width, height, data: Buffer.from(base64, "base64") };
}

// Mean absolute difference per channel (RGB) between two frames, over the pixels `where(x, y)` accepts.
export function meanDifference(a, b, where = () => true) {
  if (a.width !== b.width || a.height !== b.height) throw new Error("frames of different sizes");
  let sum = 0;
  let count = 0;
  let changed = 0;
  for (let y = 0; y < a.height; y++) {
    for (let x = 0; x < a.width; x++) {
      if (!where(x, y)) continue;
      const i = (y * a.width + x) * 4;
      const d = Math.abs(a.data[i] - b.data[i]) + Math.abs(a.data[i + 1] - b.data[i + 1]) +
        Math.abs(a.data[i + 2] - b.data[i + 2]);
      sum += d / 3;
      if (d > 12) changed++;
      count++;
    }
  }
  return { mean: count ? sum / count : 0, changedFraction: count ? changed / count : 0, count };
}

export function meanBrightness(frame) {
  let sum = 0;
  for (let i = 0; i < frame.data.length; i += 4) sum += (frame.data[i] + frame.data[i + 1] + frame.data[i + 2]) / 3;
  return sum / (frame.data.length / 4);
}

export async function screenshot(page, name) {
  const path = artifactPath(name);
  await page.screenshot({ path });
  return path;
}

// The stage's top-left corner in page coordinates, to aim the mouse at session pixels.
export async function stageOrigin(page) {
  const box = await page.locator("#stage").boundingBox();
  return { x: box.x, y: box.y, width: box.width, height: box.height };
}
