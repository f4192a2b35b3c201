// Where the web tests find the unveil binary, the browser and the web client, and where they write artefacts.
import { existsSync, mkdirSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

export const testsDir = resolve(dirname(fileURLToPath(import.meta.url)), "..");
export const sourceDir = resolve(testsDir, "..", "..");

// The browser under test: chromium (the default, and CI's), or firefox where it is installed.
export const browserPaths = {
  chromium: process.env.UNVEIL_CHROMIUM ?? "/usr/bin/chromium",
  firefox: process.env.UNVEIL_FIREFOX ?? "/usr/bin/firefox-esr",
};
export const browserName = process.env.UNVEIL_WEB_BROWSER ?? "chromium";
export const browserPath = browserPaths[browserName];
export const unveilBinary = process.env.UNVEIL_BINARY ?? join(sourceDir, "build", "app", "unveil");
// Writes the lens path test's gap scene (tests/web/gap_scene_writer.cpp).
export const gapSceneWriter = process.env.UNVEIL_GAP_SCENE_WRITER ??
  join(sourceDir, "build", "tests", "web", "unveil_gap_scene_writer");
export const webDir = process.env.UNVEIL_WEB_DIR ?? join(sourceDir, "web");
const artifactsRoot = process.env.UNVEIL_WEB_ARTIFACTS ?? join(sourceDir, "build", "test-artifacts", "web");
export const artifactsDir = browserName === "chromium" ? artifactsRoot : join(artifactsRoot, browserName);

// What the tests lack to run here in `browser`, or null when everything they need is present.
export function missingPrerequisite(browser = browserName) {
  const path = browserPaths[browser];
  if (!path) return `a browser named chromium or firefox, not "${browser}"`;
  if (!existsSync(path)) return `${browser} at ${path} (apt-get install ${browser === "firefox" ? "firefox-esr" : browser})`;
  if (!existsSync(join(testsDir, "node_modules", "playwright-core"))) {
    return `playwright-core in ${testsDir}/node_modules (run npm ci there)`;
  }
  if (!existsSync(unveilBinary)) return `the unveil binary at ${unveilBinary} (or set UNVEIL_BINARY)`;
  return null;
}

export function artifactPath(name) {
  mkdirSync(artifactsDir, { recursive: true });
  return join(artifactsDir, name);
}
