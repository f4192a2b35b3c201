// The web client's link quality rule (web/js/link_quality.js) on a fake clock: when it takes slow-link, when it
// tries full again, and what a manual choice holds. No browser or server.
import assert from "node:assert/strict";
import { describe, test } from "node:test";

import {
  FIRST_RETRY_MS, LATE_TICK_MS, LIMITED_WINDOWS, LinkQuality, MAX_RETRY_MS, TARGET_FPS, TRY_WINDOWS, WINDOW_MS,
} from "../../web/js/link_quality.js";

function rule() {
  const clock = { ms: 1000 };
  const sent = [];
  const quality = new LinkQuality({ now: () => clock.ms, onPreset: (preset) => sent.push(preset) });
  // One window: `commands` view commands, `frames` interactive frames of `bytes` each that took `costMs` to render
  // and encode; then the window closes.
  const window = ({ commands = 30, frames = 30, costMs = 10, bytes = 8000 } = {}) => {
    for (let i = 0; i < commands; i++) quality.commandSent();
    for (let i = 0; i < frames; i++) {
      quality.frameReceived({ interactive: true, renderMs: costMs * 0.9, encodeMs: costMs * 0.1 }, bytes);
    }
    // The page's timer looks at the window four times, as the client's does.
    for (let i = 0; i < 4; i++) {
      clock.ms += WINDOW_MS / 4;
      quality.tick();
    }
  };
  const windows = (n, figures) => {
    for (let i = 0; i < n; i++) window(figures);
  };
  return { quality, clock, sent, window, windows };
}

// Frames at 40 % of the target while the server could send them all: the link limits.
const THROTTLED = { commands: 60, frames: 12, costMs: 10 };
const FREE = { commands: 60, frames: TARGET_FPS, costMs: 10 };

describe("link quality rule", () => {
  test("frames as fast as the server renders them keep full", () => {
    const { quality, sent, windows } = rule();
    windows(20, FREE);
    // The renderer, not the link, limits: 10 frames/s of 95 ms each.
    windows(20, { commands: 60, frames: 10, costMs: 95 });
    // Fewer commands than the target: the frames follow them.
    windows(20, { commands: 8, frames: 8, costMs: 10 });
    assert.equal(quality.preset, "full");
    assert.deepEqual(sent, []);
    assert.equal(quality.last.limited, false);
  });

  test("a link that carries under half of the frames gets slow-link after the windows in a row", () => {
    const { quality, sent, window, windows } = rule();
    windows(3, FREE);
    windows(LIMITED_WINDOWS - 1, THROTTLED);
    assert.equal(quality.preset, "full", "one limited window is not enough");
    window(FREE);
    windows(LIMITED_WINDOWS - 1, THROTTLED);
    assert.equal(quality.preset, "full", "a good window in between starts the count again");
    window(THROTTLED);
    assert.equal(quality.preset, "slow-link");
    assert.deepEqual(sent, ["slow-link"]);
    assert.ok(quality.last.limited);
    assert.ok(Math.abs(quality.last.bitsPerSecond - 12 * 8000 * 8) < 1e-6, "bits per second of the window");
  });

  test("a slow drag gets a still frame between its commands, and they count", () => {
    const { quality, clock, windows } = rule();
    // Six commands a second, 170 ms apart: each interactive frame is followed by a still one 150 ms after its
    // command, and the two commands that come while the still frame renders share the next interactive frame.
    for (let i = 0; i < 10 * LIMITED_WINDOWS; i++) {
      for (let step = 0; step < 4; step++) {
        if (step % 2 === 0) {
          for (let c = 0; c < 3; c++) quality.commandSent();
          quality.frameReceived({ interactive: true, renderMs: 20, encodeMs: 1 }, 5000);
          quality.frameReceived({ interactive: false, renderMs: 60, encodeMs: 3 }, 40000);
        }
        clock.ms += WINDOW_MS / 4;
        quality.tick();
      }
    }
    assert.equal(quality.preset, "full");
    assert.equal(quality.last.limited, false);
  });

  test("a link that brings no frames at all while the input moves is limited", () => {
    const { quality, windows } = rule();
    windows(2, FREE);
    windows(LIMITED_WINDOWS, { commands: 60, frames: 0 });
    assert.equal(quality.preset, "slow-link");
  });

  test("windows without input say nothing", () => {
    const { quality, window, windows } = rule();
    windows(2, FREE);
    windows(LIMITED_WINDOWS - 1, THROTTLED);
    // The user stops: few commands, the still frame alone.
    windows(5, { commands: 1, frames: 1, costMs: 55, bytes: 60000 });
    assert.equal(quality.preset, "full");
    assert.equal(quality.limitedInRow, LIMITED_WINDOWS - 1, "the idle windows neither count nor break the count");
    window(THROTTLED);
    assert.equal(quality.preset, "slow-link");
  });

  test("a window in which the page's timer came late says nothing of the link", () => {
    const { quality, clock, window, windows } = rule();
    windows(2, FREE);
    const judged = quality.judged;
    for (let i = 0; i < 2 * LIMITED_WINDOWS; i++) {
      for (let c = 0; c < THROTTLED.commands; c++) quality.commandSent();
      clock.ms += LATE_TICK_MS + 1;
      quality.tick();
      clock.ms += WINDOW_MS;
      quality.tick();
    }
    assert.equal(quality.judged, judged, "no late window was judged");
    assert.equal(quality.preset, "full");
    window(THROTTLED);
    assert.equal(quality.judged, judged + 1, "timely windows are judged again");
  });

  test("slow-link tries full again after a while; a failed try waits twice as long, a good one stays", () => {
    const { quality, clock, sent, windows } = rule();
    windows(LIMITED_WINDOWS, THROTTLED);
    const switchedAt = clock.ms;
    // The link is fine on slow-link (its frames are smaller); before the retry time it stays.
    while (clock.ms + WINDOW_MS < switchedAt + FIRST_RETRY_MS) windows(1, FREE);
    assert.equal(quality.preset, "slow-link");
    windows(1, FREE);
    assert.equal(quality.preset, "full", "tried again");
    assert.ok(quality.trying);
    // Full is still too much for the link: back to slow-link, and the next try comes after twice the time.
    windows(LIMITED_WINDOWS, THROTTLED);
    assert.equal(quality.preset, "slow-link");
    assert.equal(quality.retryMs, 2 * FIRST_RETRY_MS);
    const backAt = clock.ms;
    while (clock.ms + WINDOW_MS < backAt + 2 * FIRST_RETRY_MS) windows(1, FREE);
    assert.equal(quality.preset, "slow-link");
    windows(1, FREE);
    assert.equal(quality.preset, "full");
    // This time the link carries full: after the trial windows it stays, and the wait is back to the first.
    windows(TRY_WINDOWS, FREE);
    assert.equal(quality.trying, false);
    assert.equal(quality.retryMs, FIRST_RETRY_MS);
    windows(30, FREE);
    assert.deepEqual(sent, ["slow-link", "full", "slow-link", "full"]);
    // The wait never grows past the maximum.
    for (let i = 0; i < 10; i++) {
      windows(LIMITED_WINDOWS, THROTTLED);
      const at = clock.ms;
      while (clock.ms < at + quality.retryMs) windows(1, FREE);
    }
    assert.ok(quality.retryMs <= MAX_RETRY_MS);
  });

  test("a manual choice is sent at once and holds; custom sends nothing", () => {
    const { quality, sent, windows } = rule();
    quality.setMode("full");
    assert.deepEqual(sent, ["full"], "a choice is sent even when the preset is the same");
    windows(10, THROTTLED);
    assert.equal(quality.preset, "full");
    assert.ok(quality.last.limited, "the link is still measured");
    quality.setMode("slow-link");
    windows(60, FREE);
    assert.equal(quality.preset, "slow-link", "no retry of full in a manual choice");
    quality.setMode("custom");
    windows(10, THROTTLED);
    assert.deepEqual(sent, ["full", "slow-link"]);
    // Auto again: the rule takes over from the preset in use.
    quality.setMode("auto");
    assert.deepEqual(sent, ["full", "slow-link", "slow-link"]);
    assert.throws(() => quality.setMode("fast"), /unknown link quality mode/);
  });
});
