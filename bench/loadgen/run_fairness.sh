#!/usr/bin/env bash
# Fairness under REST load: one interactive 640x480 session alone, then the same session while 4 clients keep
# 7680x4320 REST renders running. Starts `unveil serve` (BACKEND cpu or cuda), writes the loadgen JSON to OUT_DIR
# and prints the session's frame rate and p99 latency in both runs with their ratios.
# usage: bench/loadgen/run_fairness.sh BUILD_DIR OUT_DIR [BACKEND] [DEMO_SIZE] [SECONDS] [PORT]
set -euo pipefail
source "$(dirname "$0")/serve_lib.sh"
build=${1:?build dir}
out=${2:?output dir}
backend=${3:-cpu}
demo=${4:-256}
seconds=${5:-20}
port=${6:-18090}
mkdir -p "$out"
startServer "$build" "$out/serve.log" --backend "$backend" --port "$port" --demo-size "$demo" --log-level warn
loadgen="$build/bench/loadgen/unveil_loadgen"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
"$loadgen" --port "$port" --clients 1 --duration "$seconds" --rate 30 --width 640 --height 480 \
  --out "$out/alone.json" > /dev/null
"$loadgen" --port "$port" --mode rest --clients 4 --duration "$((seconds + 10))" --width 7680 --height 4320 \
  --out "$out/rest-8k.json" > /dev/null &
rest=$!
sleep 5  # the renders are running and cut into bands
"$loadgen" --port "$port" --clients 1 --duration "$seconds" --rate 30 --width 640 --height 480 \
  --out "$out/with-rest.json" > /dev/null
wait $rest || true
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
curl -s "http://127.0.0.1:$port/api/v1/metrics" > "$out/metrics.txt" || true
python3 - "$out" <<'PY'
import json, sys, os
out = sys.argv[1]
def load(name):
    with open(os.path.join(out, name)) as f:
        return json.load(f)
alone, busy, rest = load("alone.json"), load("with-rest.json"), load("rest-8k.json")
def fps(r): return r["total"]["framesPerSecondPerClient"]
def p99(r): return r["latencyMs"]["p99"]
print(json.dumps({"alone": {"fps": fps(alone), "p99Ms": p99(alone)},
                  "withRest": {"fps": fps(busy), "p99Ms": p99(busy)},
                  "fpsRatio": fps(busy) / fps(alone) if fps(alone) else None,
                  "p99Ratio": p99(busy) / p99(alone) if p99(alone) else None,
                  "alonePercentiles": alone["latencyMs"], "withRestPercentiles": busy["latencyMs"],
                  "rest": {"renders": rest["total"]["frames"], "errors": rest["total"]["errorCodes"],
                           "latencyMs": rest["latencyMs"]}}, indent=1))
PY
