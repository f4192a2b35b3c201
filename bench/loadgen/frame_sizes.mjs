// Frame sizes of one session on a running `unveil serve` (loopback), with the wire format of protocol/PROTOCOL.md
// alone: opens VOLUME at WIDTHxHEIGHT, sets a quality preset, zooms in by ZOOM, then orbits STEPS steps of DEGREES,
// STEP_MS apart (each step gets an interactive frame and, 150 ms later, a still one), and prints one JSON line: the
// mean and largest bytes of the interactive and the still frames that show the orbit (whole frame messages).
// usage: node --experimental-websocket bench/loadgen/frame_sizes.mjs --port PORT [--volume demo-bag]
//          [--width 1280] [--height 720] [--preset full] [--zoom 1] [--steps 24] [--degrees 15] [--step-ms 350]
const options = { port: 8080, volume: "demo-bag", width: 1280, height: 720, preset: "full", zoom: 1, steps: 24,
                  degrees: 15, "step-ms": 350 };
const args = process.argv.slice(2);
for (let i = 0; i < args.length; i += 2) {
  const name = args[i].replace(/^--/, "");
  if (!(name in options) || i + 1 >= args.length) {
    console.error(`frame_sizes: unknown option or missing value: ${args[i]}`);
    process.exit(2);
  }
  options[name] = typeof options[name] === "number" ? Number(args[i + 1]) : args[i + 1];
}
// A run is bounded: it gives up when the server does not answer in time.
const TIMEOUT_MS = 120000;
const SETTLE_MS = 1500;

const ws = new WebSocket(`ws://127.0.0.1:${options.port}/api/v1/session`);
ws.binaryType = "arraybuffer";
let nextId = 1;
let firstOrbitId = Infinity;
const interactive = [];
const still = [];
const send = (command) => ws.send(JSON.stringify({ id: nextId++, ...command }));
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
setTimeout(() => {
  console.error("frame_sizes: timed out");
  process.exit(1);
}, TIMEOUT_MS).unref();

ws.onmessage = async (event) => {
  if (typeof event.data === "string") {
    const message = JSON.parse(event.data);
    if (message.type === "error") console.error("frame_sizes: server error", JSON.stringify(message.error));
    if (message.type !== "hello") return;
    send({ type: "quality", preset: options.preset });
    send({ type: "open", volume: options.volume, width: options.width, height: options.height });
    if (options.zoom !== 1) send({ type: "camera", zoom: options.zoom });
    await sleep(SETTLE_MS);
    firstOrbitId = nextId;
    for (let i = 0; i < options.steps; i++) {
      send({ type: "camera", orbit: [options.degrees, 0] });
      await sleep(options["step-ms"]);
    }
    await sleep(SETTLE_MS);
    const summary = (frames) => ({
      frames: frames.length,
      meanBytes: Math.round(frames.reduce((sum, f) => sum + f.bytes, 0) / Math.max(1, frames.length)),
      maxBytes: Math.max(0, ...frames.map((f) => f.bytes)),
      pixels: frames.length ? [frames[0].width, frames[0].height] : null,
      jpegQuality: frames.length ? frames[0].jpegQuality : null,
    });
    console.log(JSON.stringify({ ...options, interactive: summary(interactive), still: summary(still) }));
    process.exit(0);
  }
  const view = new DataView(event.data);
  const lastCommandId = Number(view.getBigUint64(16, true));
  if (lastCommandId < firstOrbitId) return; // the view before the orbit
  const frame = { bytes: event.data.byteLength, width: view.getUint16(24, true), height: view.getUint16(26, true),
                  jpegQuality: view.getUint16(40, true) };
  (view.getUint16(6, true) & 2 ? still : interactive).push(frame);
};
ws.onerror = () => {
  console.error("frame_sizes: connection failed");
  process.exit(1);
};
