#!/usr/bin/env bash
# Clients that stop reading: HEALTHY sessions with the lens (the load generator's script) for SECONDS alone, then
# again beside STALLED sessions that stop reading after their first frame and keep sending commands (each one the
# server closes is replaced at once), against one `unveil serve` (BACKEND cpu or cuda). Samples the server's
# resident memory every second and prints, per stalled client, the memory the server holds for it (the mean
# resident memory of the second run less that of the first, over STALLED), and the healthy sessions' p99 in both.
# SERVE_ARGS go to the server.
# usage: bench/loadgen/run_stalled.sh BUILD_DIR OUT_DIR [BACKEND] [HEALTHY] [STALLED] [SECONDS] [DEMO_SIZE] [PORT]
set -euo pipefail
source "$(dirname "$0")/serve_lib.sh"
build=${1:?build dir}
out=${2:?output dir}
backend=${3:-cpu}
healthy=${4:-6}
stalled=${5:-2}
seconds=${6:-60}
demo=${7:-256}
port=${8:-18097}
mkdir -p "$out"
startServer "$build" "$out/serve.log" --backend "$backend" --port "$port" --demo-size "$demo" --log-level warn \
  --max-sessions-per-client "$((healthy + stalled))" ${SERVE_ARGS:-}
phase() {  # phase NAME STALLED: one load generator run, the server's VmRSS (KiB) a second into NAME.tsv
  "$build/bench/loadgen/unveil_loadgen" --port "$port" --clients "$healthy" --stalled "$2" --duration "$seconds" \
    --rate 30 --width 640 --height 480 --out "$out/$1.json" > "$out/$1.txt" &
  local load=$!
  : > "$out/$1.tsv"
  while kill -0 "$load" 2>/dev/null; do
    awk '/VmRSS/ {print $2}' "/proc/$server/status" >> "$out/$1.tsv"
    sleep 1
  done
  wait "$load"
}
phase alone 0
phase beside "$stalled"
python3 - "$out" "$stalled" <<'PY'
import json, os, sys
out, stalled = sys.argv[1], int(sys.argv[2])
def samples(name):
    rows = [int(x) for x in open(os.path.join(out, name + ".tsv")) if x.strip()]
    return rows[len(rows) // 5:] or rows  # the first fifth is the sessions starting
alone, beside = samples("alone"), samples("beside")
a, b = json.load(open(os.path.join(out, "alone.json"))), json.load(open(os.path.join(out, "beside.json")))
mean = lambda xs: sum(xs) / len(xs)
print(json.dumps({
    "rssMeanKiB": {"alone": round(mean(alone)), "beside": round(mean(beside))},
    "rssMaxKiB": {"alone": max(alone), "beside": max(beside)},
    "perStalledClientKiB": round((mean(beside) - mean(alone)) / stalled, 1),
    "healthyP99Ms": {"alone": a["latencyMs"]["p99"], "beside": b["latencyMs"]["p99"]},
    "healthyP99Ratio": b["latencyMs"]["p99"] / a["latencyMs"]["p99"] if a["latencyMs"]["p99"] else None,
    "healthyFramesPerSecondPerClient": {"alone": a["total"]["framesPerSecondPerClient"],
                                        "beside": b["total"]["framesPerSecondPerClient"]},
    "healthyErrors": {"alone": a["total"]["errors"], "beside": b["total"]["errors"]},
    "stalled": b.get("stalled")}, indent=1))
PY
