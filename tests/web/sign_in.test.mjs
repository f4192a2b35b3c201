// Signing in to a server with API tokens in headless Chromium: the sign-in form, a refused token, the session cookie
// that then opens the WebSocket session, and signing out.
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { browserName, missingPrerequisite, unveilBinary } from "./support/environment.mjs";
import { waitForStill, screenshot } from "./support/page_tools.mjs";
import { startServer } from "./support/unveil_server.mjs";

const skipReason = missingPrerequisite();

describe(`signing in, in ${browserName}`, { skip: skipReason ?? false, timeout: 120000 }, () => {
  let server;
  let browser;
  let dir;
  let token;

  before(async () => {
    dir = mkdtempSync(join(tmpdir(), "unveil-sign-in-"));
    const tokensFile = join(dir, "tokens.json");
    const made = spawnSync(unveilBinary, ["token", "new", "--user", "sam", "--role", "screener",
                                          "--tokens-file", tokensFile], { encoding: "utf8" });
    assert.equal(made.status, 0, made.stderr);
    token = made.stdout.trim();
    server = await startServer({ demoSize: 64, extraArgs: ["--auth", "tokens", "--tokens-file", tokensFile] });
    browser = await launchBrowser({ width: 640, height: 420 });
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
    if (dir) rmSync(dir, { recursive: true, force: true });
  });

  test("the form asks for a token, refuses a wrong one, and the right one opens the session", async () => {
    const page = await browser.context.newPage();
    await page.goto(server.url);
    await page.waitForSelector("#sign-in-dialog:not([hidden])", { timeout: 10000 });
    assert.equal(await page.evaluate(() => window.unveil), undefined, "nothing runs before signing in");
    await page.fill("#sign-in-token", "unveil_wrong.guess");
    await page.click("#sign-in-form button[type=submit]");
    await page.waitForFunction(() => document.getElementById("sign-in-error").textContent.length > 0);
    await page.fill("#sign-in-token", token);
    await page.click("#sign-in-form button[type=submit]");
    await waitForStill(page, 0);
    assert.equal(await page.isHidden("#sign-in-dialog"), true);
    assert.match(await page.textContent("#signed-in-user"), /sam \(screener\)/);
    const cookies = await browser.context.cookies(server.url);
    const session = cookies.find((c) => c.name === "unveil_session");
    assert.ok(session, "the session cookie is set");
    assert.equal(session.httpOnly, true);
    assert.equal(session.sameSite, "Strict");
    assert.equal(await page.evaluate(() => document.cookie.includes("unveil_session")), false,
                 "scripts cannot read it");
    await screenshot(page, "10-signed-in.png");

    await page.click("#sign-out-button");
    await page.waitForSelector("#sign-in-dialog:not([hidden])", { timeout: 10000 });
    const after = await fetch(new URL("/api/v1/whoami", server.url), {
      headers: { Cookie: `unveil_session=${session.value}` },
    });
    assert.equal(after.status, 401, "the old cookie no longer signs anyone in");
    await page.close();
  });
});
