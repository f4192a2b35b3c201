// Where the web tests find the unveil binary, the browser and the web client, and where they write artefacts.
import { existsSync, mkdirSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

export const testsDir = resolve(dirname(fileURLToPath(import.meta.url)), "..");
export const sourceDir = resolve(testsDir, "..", "..");

export const chromiumPath = process.env.UNVEIL_CHROMIUM ?? "/usr/bin/chromium";
export const unveilBinary = process.env.UNVEIL_BINARY ?? join(sourceDir, "build", "app", "unveil");
export const webDir = process.env.UNVEIL_WEB_DIR ?? join(sourceDir, "web");
export const artifactsDir = process.env.UNVEIL_WEB_ARTIFACTS ?? join(sourceDir, "build", "test-artifacts", "web");

// Why the tests cannot run here, or null when everything they need is present.
export function missingPrerequisite() {
  if (!existsSync(chromiumPath)) return `chromium not found at ${chromiumPath} (apt-get install chromium)`;
  if (!existsSync(join(testsDir, "node_modules", "playwright-core"))) {
    return `playwright-core not installed in ${testsDir} (run npm ci there)`;
  }
  if (!existsSync(unveilBinary)) return `unveil binary not found at ${unveilBinary} (set UNVEIL_BINARY)`;
  return null;
}

export function artifactPath(name) {
  mkdirSync(artifactsDir, { recursive: true });
  return join(artifactsDir, name);
}
