// ctest's entry point for the web tests: exits 77 (skipped) without chromium or node_modules, else runs node --test
// once per browser of UNVEIL_WEB_BROWSERS (default: chromium; "chromium,firefox" adds Firefox where installed).
import { spawnSync } from "node:child_process";
import { readdirSync } from "node:fs";
import { missingPrerequisite, testsDir } from "./support/environment.mjs";

const SKIPPED = 77;

const browsers = (process.env.UNVEIL_WEB_BROWSERS ?? "chromium").split(",").map((b) => b.trim()).filter(Boolean);
const files = readdirSync(testsDir).filter((name) => name.endsWith(".test.mjs")).sort();
let ran = 0;
let failed = false;
for (const browser of browsers) {
  const reason = missingPrerequisite(browser);
  if (reason) {
    console.log(`skipped (${browser}): the web client tests need ${reason}`);
    continue;
  }
  console.log(`web client tests in ${browser}`);
  const result = spawnSync(process.execPath, ["--test", "--test-concurrency=1", ...files], {
    cwd: testsDir,
    env: { ...process.env, UNVEIL_WEB_BROWSER: browser },
    stdio: "inherit",
  });
  ran++;
  if (result.status !== 0) failed = true;
}
process.exit(failed ? 1 : ran === 0 ? SKIPPED : 0);
