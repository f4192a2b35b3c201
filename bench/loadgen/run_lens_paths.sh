#!/usr/bin/env bash
# The lens's automatic path in the frame against on the path workers: for each variant a fresh `unveil serve`,
# then CLIENTS sessions of the load generator's lens-orbit script (the lens opened on the visible tip of the demo
# bag's shuriken, behind the mugs, then a steady turn of 0.75 to 0.94 degrees a command at 30 commands/s, each
# session a little faster than the one before; the path automatic: straight, through the gap, or searched).
# Variants are values of --lens-path-workers ("0": the path chosen in the frame on the render worker, as before
# the path workers; "auto": the default). Prints per variant frames/s (in all, slowest and fastest session),
# command-to-frame p50/p99, the server's CPU time per frame (user and system, all its threads) and how long a
# session's step holds its render worker on average (unveil_session_step_seconds: with the path in the frame,
# the path's checks and searches); the load generator's JSON and each server's log and /metrics go to OUT_DIR.
# usage: bench/loadgen/run_lens_paths.sh BUILD_DIR OUT_DIR [CLIENTS] [DURATION_S] [SERVE_OPTION...]
#   CLIENTS 4 and DURATION_S 15 by default. SERVE_OPTIONs go to every server after the defaults --backend cpu
#   --demo-size 256 --max-sessions-per-client CLIENTS (later ones win).
#   environment: VARIANTS ("0 auto"), WIDTH and HEIGHT (320 x 240), PORT (18090), LOADGEN_THREADS (2),
#   LENS_TARGET (shuriken, or battery), UNVEIL and LOADGEN (the two commands, split at spaces; default
#   BUILD_DIR/app/unveil and BUILD_DIR/bench/loadgen/unveil_loadgen; through a wrapper such as
#   "bash .gpu/run unveil" the CPU time is the wrapper's, not the server's).
# The GPU machine (64 sessions at 1280x720 on the CUDA backend):
#   WIDTH=1280 HEIGHT=720 LOADGEN_THREADS=8 bench/loadgen/run_lens_paths.sh build out 64 20 \
#     --backend cuda --demo-size 512 --io-threads 4 --max-sessions-per-client 64
set -euo pipefail
build=${1:?build dir}
out=${2:?output dir}
clients=${3:-4}
duration=${4:-15}
shift $(( $# < 4 ? $# : 4 ))
variants=${VARIANTS:-"0 auto"}
width=${WIDTH:-320}
height=${HEIGHT:-240}
port=${PORT:-18090}
read -ra unveil <<< "${UNVEIL:-$build/app/unveil}"
read -ra loadgen <<< "${LOADGEN:-$build/bench/loadgen/unveil_loadgen}"
mkdir -p "$out"
server=
stopServer() {
  if [ -n "$server" ]; then
    kill -TERM "$server" 2>/dev/null || true
    wait "$server" 2>/dev/null || true
    server=
  fi
}
trap stopServer EXIT
# The server's CPU time so far (user and system, clock ticks).
cpuTicks() { awk '{print $14 + $15}' "/proc/$server/stat"; }
echo "lens paths: $clients session(s), ${width}x${height}, ${duration} s each; $(nproc) cores; load $(cut -d' ' -f1-3 /proc/loadavg)"
for variant in $variants; do
  workers=()
  [ "$variant" = auto ] || workers=(--lens-path-workers "$variant")
  log="$out/serve-$variant.log"
  : > "$log"
  "${unveil[@]}" serve --port "$port" --log-level warn --backend cpu --demo-size 256 --max-sessions-per-client "$clients" \
    "$@" "${workers[@]}" > "$log" 2>&1 &
  server=$!
  for _ in $(seq 1 600); do grep -q "serving" "$log" && break; sleep 0.1; done
  grep -q "serving" "$log" || { echo "the server did not start: $log"; exit 1; }
  cpuBefore=$(cpuTicks)
  "${loadgen[@]}" --port "$port" --clients "$clients" --duration "$duration" --rate 30 --width "$width" --height "$height" \
    --script lens-orbit --lens-target "${LENS_TARGET:-shuriken}" --threads "${LOADGEN_THREADS:-2}" --out "$out/lens-orbit-$variant.json" > "$out/loadgen-$variant.txt"
  cpuAfter=$(cpuTicks)
  curl -s "http://127.0.0.1:$port/api/v1/metrics" > "$out/metrics-$variant.txt" || true
  stopServer
  python3 - "$out/lens-orbit-$variant.json" "$variant" $((cpuAfter - cpuBefore)) "$(getconf CLK_TCK)" \
    "$out/metrics-$variant.txt" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
fps = [c["framesPerSecond"] for c in d["perClient"]]
failed = [c["failure"] for c in d["perClient"] if c["failure"]]
frames = max(1, d["total"]["frames"])
cpuMs = 1000.0 * int(sys.argv[3]) / int(sys.argv[4])
step = {}
for line in open(sys.argv[5]):
    for part in ("sum", "count"):
        if line.startswith(f"unveil_session_step_seconds_{part} "):
            step[part] = float(line.split()[1])
stepMs = 1000.0 * step.get("sum", 0.0) / max(1.0, step.get("count", 0.0))
print(f"--lens-path-workers {sys.argv[2]}: {d['total']['framesPerSecond']:.1f} frames/s in all, "
      f"{min(fps):.1f} to {max(fps):.1f} per session; command-to-frame p50 {d['latencyMs']['p50']:.1f} ms, "
      f"p99 {d['latencyMs']['p99']:.1f} ms ({d['latencyMs']['samples']} commands); "
      f"server CPU {cpuMs / frames:.1f} ms a frame; session step {stepMs:.2f} ms on average; errors {d['total']['errors']}"
      + (f"; failed: {failed[0]}" if failed else ""))
PY
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
