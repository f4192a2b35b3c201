#!/usr/bin/env bash
# A session measured by a client that uses no project code (bench/loadgen/ws_lens_client.py, Python's websockets)
# while the load generator's lens-orbit script drives OTHERS more sessions on the same server: the client's frames a
# second and command-to-frame latency beside the load generator's own, in one run. The client's websockets comes
# from PYTHONPATH where the machine has none (bench/gpu/prepare_all.sh bundles Debian's pure-Python copy).
# usage: bench/loadgen/run_ws_client.sh BUILD_DIR OUT_DIR [OTHERS] [DURATION_S] [SERVE_OPTION...]
#   OTHERS 63 and DURATION_S 25 by default; environment WIDTH and HEIGHT (1280 x 720), PORT (18095), LOADGEN_THREADS
#   (8), PYTHON (python3). SERVE_OPTIONs go to the server after --demo-size 512 --max-sessions-per-client OTHERS+1.
# The GPU machine: bench/loadgen/run_ws_client.sh BUILD OUT 63 25 --backend cuda --io-threads 4
set -euo pipefail
build=${1:?build dir}
out=${2:?output dir}
others=${3:-63}
duration=${4:-25}
shift $(( $# < 4 ? $# : 4 ))
width=${WIDTH:-1280}
height=${HEIGHT:-720}
port=${PORT:-18095}
here=$(cd "$(dirname "$0")" && pwd)
source "$here/serve_lib.sh"
mkdir -p "$out"
sessions=$((others + 1))
startServer "$build" "$out/serve.log" --port "$port" --log-level warn --demo-size 512 \
  --max-sessions "$sessions" --max-sessions-per-client "$sessions" "$@"
echo "ws client beside $others load-generator sessions, ${width}x${height}, $duration s; $(nproc) cores"
loadgen=
if [ "$others" -gt 0 ]; then
  "$build/bench/loadgen/unveil_loadgen" --port "$port" --clients "$others" --duration "$duration" --rate 30 \
    --width "$width" --height "$height" --script lens-orbit --threads "${LOADGEN_THREADS:-8}" \
    --out "$out/lens-orbit.json" > "$out/loadgen.txt" 2>&1 &
  loadgen=$!
fi
# The client starts once the others are open and orbiting, and ends before them.
sleep 3
"${PYTHON:-python3}" "$here/ws_lens_client.py" --port "$port" --width "$width" --height "$height" --rate 30 \
  --duration "$((duration > 8 ? duration - 6 : duration))" > "$out/ws-client.json"
[ -n "$loadgen" ] && wait "$loadgen"
echo "ws client: $(cat "$out/ws-client.json")"
# What the server said (warnings and errors), and the machine's load: a slow run says here why, where the folder
# does not come back.
echo "load $(cut -d' ' -f1-3 /proc/loadavg); the server's log, last lines:"
tail -5 "$out/serve.log"
if [ -n "$loadgen" ]; then
  python3 - "$out/lens-orbit.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
fps = [c["framesPerSecond"] for c in d["perClient"]]
print(f"load generator: {d['total']['framesPerSecond']:.1f} frames/s in all, {min(fps):.1f} to {max(fps):.1f} per session; "
      f"command-to-frame p50 {d['latencyMs']['p50']:.1f} ms, p99 {d['latencyMs']['p99']:.1f} ms; errors {d['total']['errors']}")
PY
fi
