// A sign-in that ends while the screener works, in headless Chromium: a token revoked by a supervisor through the
// tokens API, a token taken out of the tokens file, a login signed out from elsewhere. The open session is closed
// and the next REST call refused at once, the page says the sign-in has ended and sends nothing more.
import assert from "node:assert/strict";
import { spawnSync } from "node:child_process";
import { mkdirSync, readFileSync, renameSync, rmSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { launchBrowser } from "./support/browser.mjs";
import { artifactPath, browserName, missingPrerequisite, unveilBinary } from "./support/environment.mjs";
import { screenshot, settle, stageOrigin } from "./support/page_tools.mjs";
import { startServer } from "./support/unveil_server.mjs";

const VIEWPORT = { width: 720, height: 420 };
const skipReason = missingPrerequisite();

// A 32^3 uint8 scan with a dense block in the middle (a pick at the centre of the opening view hits it); `value`
// makes each bag's bytes its own, so that the queue takes none for a copy.
function blockScan(value) {
  const n = 32;
  const header = `NRRD0004\ntype: uint8\ndimension: 3\nsizes: ${n} ${n} ${n}\nspacings: 4 4 4\nencoding: raw\n\n`;
  const data = Buffer.alloc(n * n * n);
  for (let z = 10; z < 22; z++) {
    for (let y = 10; y < 22; y++) {
      for (let x = 10; x < 22; x++) data[(z * n + y) * n + x] = value;
    }
  }
  return Buffer.concat([Buffer.from(header), data]);
}

function newToken(tokensFile, user, role) {
  const made = spawnSync(unveilBinary, ["token", "new", "--user", user, "--role", role, "--tokens-file", tokensFile],
                         { encoding: "utf8" });
  assert.equal(made.status, 0, made.stderr);
  const token = made.stdout.trim();
  return { token, id: token.slice("unveil_".length, token.indexOf(".")) };
}

// Signs in on the screener page with `token` and waits until the queue's bag shows.
async function signInAsScreener(page, url, token) {
  await page.goto(`${url}/?mode=screener`);
  await page.waitForSelector("#sign-in-dialog:not([hidden])", { timeout: 10000 });
  await page.fill("#sign-in-token", token);
  await page.click("#sign-in-form button[type=submit]");
  await waitForBag(page);
}

async function waitForBag(page) {
  await page.waitForFunction(() => window.unveil?.screener?.bag, null, { timeout: 30000, polling: 100 });
  const bag = await page.evaluate(() => window.unveil.screener.bag);
  await page.waitForFunction((volume) => window.unveil.state?.volume === volume, `bag-${bag.id}`, { timeout: 20000 });
  await settle(page);
  return bag;
}

// Shift + double-click on the middle of the stage: a mark, through POST /api/v1/pick.
async function markMiddle(page) {
  const origin = await stageOrigin(page);
  await page.keyboard.down("Shift");
  await page.mouse.dblclick(origin.x + origin.width / 2, origin.y + origin.height / 2);
  await page.keyboard.up("Shift");
}

// The page once the sign-in has ended: the form is back with why, the toolbar says so, the session is closed.
async function expectSignedOut(page, reason, { timeoutMs = 5000 } = {}) {
  await page.waitForSelector("#sign-in-ended:not([hidden])", { timeout: timeoutMs });
  assert.equal(await page.isVisible("#sign-in-dialog"), true);
  assert.equal(await page.textContent("#sign-in-heading"), "Signed out");
  assert.match(await page.textContent("#sign-in-ended"), reason);
  assert.equal(await page.textContent("#connection-status"), "Signed out");
  await page.waitForFunction(() => window.unveil.connected === false, null, { timeout: 2000 });
}

// What the page's own fetch gets for a REST call now (the session cookie goes with it).
const pageStatus = (page, path) => page.evaluate(async (p) => (await fetch(p)).status, path);

describe(`a sign-in that ends, in ${browserName}`, { skip: skipReason ?? false, timeout: 150000 }, () => {
  let server;
  let tokensFile;
  let supervisor;
  let sam;
  let kim;

  const asSupervisor = (path, init = {}) =>
    fetch(new URL(path, server.url), { ...init, headers: { Authorization: `Bearer ${supervisor.token}`, ...init.headers } });
  const sessionsOpen = async () => (await (await fetch(new URL("/api/v1/health", server.url))).json()).sessions;
  async function waitForSessions(count) {
    const until = Date.now() + 5000;
    while ((await sessionsOpen()) !== count && Date.now() < until) await new Promise((r) => setTimeout(r, 100));
    assert.equal(await sessionsOpen(), count, "open sessions");
  }
  // A screener signed in with `token` on a new page of `browser`, at work: a bag on screen, a mark placed on it
  // through the REST API, the page's session open.
  async function screenerAtWork(browser, token) {
    const page = await browser.context.newPage();
    await signInAsScreener(page, server.url, token);
    const bag = await page.evaluate(() => window.unveil.screener.bag);
    await markMiddle(page);
    await page.waitForFunction(() => window.unveil.screener.marks.length === 1, null, { timeout: 15000 });
    await waitForSessions(1);
    return { page, bag };
  }

  // The bag as the supervisor sees it: its status and decisions.
  const bagRecord = async (id) => (await asSupervisor(`/api/v1/bags/${id}`)).json();

  before(async () => {
    const root = artifactPath("revoked-token");
    rmSync(root, { recursive: true, force: true });
    const inbox = join(root, "inbox");
    mkdirSync(inbox, { recursive: true });
    tokensFile = join(root, "tokens.json");
    supervisor = newToken(tokensFile, "sue", "supervisor");
    sam = newToken(tokensFile, "sam", "screener");
    kim = newToken(tokensFile, "kim", "screener");
    for (let i = 0; i < 3; i++) writeFileSync(join(inbox, `bag-${i}.nrrd`), blockScan(200 + i));
    server = await startServer({
      demoSize: 0,
      extraArgs: ["--auth", "tokens", "--tokens-file", tokensFile, "--tokens-poll-s", "1",
                  "--state-dir", join(root, "state"), "--inbox", inbox],
    });
  });

  after(async () => {
    await server?.stop();
  });

  test("a token revoked through the API: the session closes at once, the next REST call is refused", async () => {
    const browser = await launchBrowser(VIEWPORT);
    try {
      const { page, bag } = await screenerAtWork(browser, sam.token);
      const cookie = (await browser.context.cookies(server.url)).find((c) => c.name === "unveil_session");

      const revoked = await asSupervisor(`/api/v1/tokens/${sam.id}`, { method: "DELETE" });
      assert.equal(revoked.status, 200);
      const answer = await revoked.json();
      assert.equal(answer.sessionsClosed, 1);
      assert.equal(answer.loginsEnded, 1);

      // No input needed: the server's close says it, and the page does not reconnect.
      await expectSignedOut(page, /the token it was made with was revoked/);
      await screenshot(page, "revoked-01-api.png");
      assert.equal(await pageStatus(page, "/api/v1/whoami"), 401);
      assert.equal(await pageStatus(page, `/api/v1/bags/${bag.id}/alarms`), 401);
      const outside = await fetch(new URL("/api/v1/whoami", server.url), { headers: { Cookie: `unveil_session=${cookie.value}` } });
      assert.equal(outside.status, 401, "the login's cookie no longer signs anyone in");
      // C (outside the form) decides nothing: nothing goes out on a closed session.
      await page.evaluate(() => document.activeElement?.blur());
      await page.keyboard.press("c");
      await page.waitForTimeout(1500);
      await waitForSessions(0);
      const held = await bagRecord(bag.id);
      assert.equal(held.bag.status, "assigned");
      assert.deepEqual(held.decisions, []);

      // A token added meanwhile (no restart) signs in again from the same form: the page starts afresh, the bag
      // held given back to its user.
      const added = await asSupervisor("/api/v1/tokens", {
        method: "POST",
        headers: { "Content-Type": "application/json" },
        body: JSON.stringify({ user: "sam", role: "screener", note: "after revocation" }),
      });
      assert.equal(added.status, 201);
      sam = await added.json();
      await page.fill("#sign-in-token", sam.token);
      const reloaded = page.waitForEvent("load");
      await page.click("#sign-in-form button[type=submit]");
      await reloaded;
      const again = await waitForBag(page);
      assert.equal(again.id, bag.id);
      assert.equal(await page.isHidden("#sign-in-dialog"), true);
      assert.equal(await page.textContent("#connection-status"), "Connected");

      // Signed out from elsewhere (the login's cookie sent to POST /api/v1/logout): the server closes the session
      // at once (1008 "signed out"), and the page, with no input, says so and does not reconnect.
      await waitForSessions(1);
      const login = (await browser.context.cookies(server.url)).find((c) => c.name === "unveil_session");
      const loggedOut = await fetch(new URL("/api/v1/logout", server.url),
                                    { method: "POST", headers: { Cookie: `unveil_session=${login.value}` } });
      assert.ok(loggedOut.ok, `logout answered ${loggedOut.status}`);
      await expectSignedOut(page, /its login was signed out/);
      await waitForSessions(0);
      await screenshot(page, "revoked-02-logged-out.png");
      assert.equal(await pageStatus(page, "/api/v1/whoami"), 401);
      // Nothing goes out on the closed session, and the page stays away.
      await markMiddle(page);
      await page.waitForTimeout(1500);
      assert.equal(await page.evaluate(() => window.unveil.screener.marks.length), 0, "no mark placed");
      assert.equal(await sessionsOpen(), 0, "no reconnection");
    } finally {
      await browser.close();
    }
  });

  test("a token taken out of the tokens file: refused from the next reload of the file on", async () => {
    const browser = await launchBrowser(VIEWPORT);
    try {
      const { page, bag } = await screenerAtWork(browser, kim.token);

      // The administrator's edit: the file without kim's entry, written beside it and renamed into place.
      const contents = JSON.parse(readFileSync(tokensFile, "utf8"));
      const kept = contents.tokens.filter((entry) => entry.id !== kim.id);
      assert.equal(kept.length, contents.tokens.length - 1);
      writeFileSync(`${tokensFile}.edit`, JSON.stringify({ ...contents, tokens: kept }, null, 2), { mode: 0o600 });
      renameSync(`${tokensFile}.edit`, tokensFile);

      // Taken at the next look at the file (--tokens-poll-s 1).
      await expectSignedOut(page, /the token it was made with was revoked/, { timeoutMs: 8000 });
      await screenshot(page, "revoked-03-file.png");
      assert.equal(await pageStatus(page, "/api/v1/whoami"), 401);
      await page.evaluate(() => document.activeElement?.blur());
      await page.keyboard.press("c");
      await page.waitForTimeout(1500);
      await waitForSessions(0);
      const held = await bagRecord(bag.id);
      assert.equal(held.bag.status, "assigned");
      assert.deepEqual(held.decisions, []);
      const reloads = await (await asSupervisor("/api/v1/audit?limit=1000")).json();
      const reload = reloads.records.find((r) => r.action === "access.tokens_reloaded");
      assert.ok(reload, "the reload is in the trail");
      assert.deepEqual(reload.payload.removed.map((t) => t.id), [kim.id]);
    } finally {
      await browser.close();
    }
  });
});
