// ctest's entry point for the web tests: exits 77 (skipped) without chromium or node_modules, else runs node --test.
import { spawnSync } from "node:child_process";
import { readdirSync } from "node:fs";
import { missingPrerequisite, testsDir } from "./support/environment.mjs";

const SKIPPED = 77;

const reason = missingPrerequisite();
if (reason) {
  console.log(`skipped: the web client tests need ${reason}`);
  process.exit(SKIPPED);
}
const files = readdirSync(testsDir).filter((name) => name.endsWith(".test.mjs")).sort();
const result = spawnSync(process.execPath, ["--test", "--test-concurrency=1", ...files], {
  cwd: testsDir,
  stdio: "inherit",
});
process.exit(result.status ?? 1);
