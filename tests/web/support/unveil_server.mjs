// Starts `unveil serve` on an ephemeral port with the CPU backend and a small demo bag, and stops it.
import { spawn } from "node:child_process";
import { unveilBinary, webDir } from "./environment.mjs";

const READY_LINE = /unveil: serving (http:\/\/\S+?)\/?\s*$/m;

export async function startServer({ demoSize = 128, extraArgs = [], startTimeoutMs = 30000 } = {}) {
  const args = ["serve", "--port", "0", "--backend", "cpu", "--demo-size", String(demoSize), "--web-dir", webDir,
                "--log-level", "warn", ...extraArgs];
  const child = spawn(unveilBinary, args, { stdio: ["ignore", "pipe", "pipe"] });
  let output = "";
  const url = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`unveil serve did not start in time:\n${output}`)), startTimeoutMs);
    const onData = (chunk) => {
      output += chunk.toString();
      const match = READY_LINE.exec(output);
      if (match) {
        clearTimeout(timer);
        resolve(match[1]);
      }
    };
    child.stdout.on("data", onData);
    child.stderr.on("data", (chunk) => (output += chunk.toString()));
    child.once("exit", (code, signal) => {
      clearTimeout(timer);
      reject(new Error(`unveil serve exited (${code ?? signal}) before serving:\n${output}`));
    });
  });
  child.stderr.on("data", (chunk) => process.stderr.write(`[unveil] ${chunk}`));
  return {
    url,
    port: Number(new URL(url).port),
    async stop() {
      if (child.exitCode !== null) return;
      const exited = new Promise((resolve) => child.once("exit", resolve));
      child.kill("SIGTERM");
      const timer = setTimeout(() => child.kill("SIGKILL"), 5000);
      await exited;
      clearTimeout(timer);
    },
  };
}
