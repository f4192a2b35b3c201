#!/usr/bin/env bash
# Server load on this machine's CPU backend: starts `unveil serve`, runs the load generator with 1, 4 and 8
# sessions and 1 and 4 REST callers at 640x480, then stops the server. Results go to OUT_DIR as JSON.
# usage: bench/loadgen/run_cpu_load.sh BUILD_DIR OUT_DIR [DEMO_SIZE] [PORT]
set -euo pipefail
source "$(dirname "$0")/serve_lib.sh"
build=${1:?build dir}
out=${2:?output dir}
demo=${3:-256}
port=${4:-18080}
mkdir -p "$out"
startServer "$build" "$out/serve.log" --backend cpu --port "$port" --demo-size "$demo" --log-level warn
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
for n in 1 4 8; do
  "$build/bench/loadgen/unveil_loadgen" --port "$port" --clients "$n" --duration 10 --rate 30 \
    --width 640 --height 480 --out "$out/session-$n.json"
done
for n in 1 4; do
  "$build/bench/loadgen/unveil_loadgen" --port "$port" --mode rest --clients "$n" --duration 10 \
    --width 640 --height 480 --out "$out/rest-$n.json"
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
curl -s "http://127.0.0.1:$port/api/v1/metrics" > "$out/metrics.txt" || true
