// Launches the system's headless Chromium (or Firefox, over WebDriver BiDi) through playwright-core, never a
// downloaded browser, each time with a fresh profile.
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { browserName, browserPath } from "./environment.mjs";

const CHROMIUM_ARGS = [
  "--headless",
  "--no-sandbox",
  "--disable-gpu",
  "--disable-quic",
  "--no-first-run",
  "--disable-background-networking",
  "--disable-component-update",
  "--disable-sync",
];

export async function launchBrowser({ width = 960, height = 600 } = {}) {
  const { chromium, firefox } = await import("playwright-core");
  const profileDir = mkdtempSync(join(tmpdir(), `unveil-${browserName}-`));
  const options = { executablePath: browserPath, headless: true, viewport: { width, height }, acceptDownloads: true };
  const context = browserName === "firefox"
    ? await firefox.launchPersistentContext(profileDir, { ...options, channel: "moz-firefox" })
    : await chromium.launchPersistentContext(profileDir, { ...options, args: CHROMIUM_ARGS });
  return {
    context,
    async close() {
      await context.close().catch(() => {});
      rmSync(profileDir, { recursive: true, force: true });
    },
  };
}
