#!/usr/bin/env bash
# Soak: N sessions with the lens (the load generator's script: select, steer, close, orbit) for SECONDS against
# `unveil serve` (BACKEND cpu or cuda), sampling the server's resident memory (and, where nvidia-smi exists, the
# GPU memory the server process holds) every 10 s. Prints the samples and whether they stay within 5 % of the first
# sample taken after the first minute; the loadgen JSON (errors, frame rate, latency) goes to OUT_DIR.
# usage: bench/loadgen/run_soak.sh BUILD_DIR OUT_DIR [BACKEND] [SESSIONS] [SECONDS] [DEMO_SIZE] [PORT]
set -euo pipefail
source "$(dirname "$0")/serve_lib.sh"
build=${1:?build dir}
out=${2:?output dir}
backend=${3:-cpu}
sessions=${4:-8}
seconds=${5:-300}
demo=${6:-256}
port=${7:-18095}
mkdir -p "$out"
startServer "$build" "$out/serve.log" --backend "$backend" --port "$port" --demo-size "$demo" --log-level warn \
  --max-sessions-per-client "$sessions"
"$build/bench/loadgen/unveil_loadgen" --port "$port" --clients "$sessions" --duration "$seconds" --rate 30 \
  --width 640 --height 480 --out "$out/soak.json" > /dev/null &
load=$!
: > "$out/memory.tsv"
start=$SECONDS
while kill -0 "$load" 2>/dev/null; do
  rss=$(awk '/VmRSS/ {print $2}' "/proc/$server/status")
  # The server's own GPU memory, so that other programs on the card do not move the figure.
  gpu=0
  if command -v nvidia-smi >/dev/null; then
    gpu=$(nvidia-smi --query-compute-apps=pid,used_memory --format=csv,noheader,nounits |
          awk -F', *' -v pid="$server" '$1 == pid {print $2; found = 1} END {if (!found) print 0}')
  fi
  printf '%d\t%s\t%s\n' "$((SECONDS - start))" "$rss" "$gpu" >> "$out/memory.tsv"
  sleep 10
done
wait "$load" || true
python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
rows = [tuple(int(x) for x in line.split()) for line in open(os.path.join(out, "memory.tsv")) if line.strip()]
after = [r for r in rows if r[0] >= 60] or rows
base_rss, base_gpu = after[0][1], after[0][2]
rss_dev = max(abs(r[1] - base_rss) / base_rss for r in after) if base_rss else 0
gpu_dev = max(abs(r[2] - base_gpu) / base_gpu for r in after) if base_gpu else 0
soak = json.load(open(os.path.join(out, "soak.json")))
print(json.dumps({"samples": len(rows), "rssKiB": [r[1] for r in rows], "gpuMiB": [r[2] for r in rows],
                  "rssMaxDeviationAfterMinute": rss_dev, "gpuMaxDeviationAfterMinute": gpu_dev,
                  "flatWithin5Percent": rss_dev <= 0.05 and gpu_dev <= 0.05,
                  "errors": soak["total"]["errors"], "errorCodes": soak["total"]["errorCodes"],
                  "framesPerSecondPerClient": soak["total"]["framesPerSecondPerClient"],
                  "latencyMs": soak["latencyMs"]}, indent=1))
PY
