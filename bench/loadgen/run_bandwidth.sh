#!/usr/bin/env bash
# Bandwidth of one session: starts `unveil serve`, then for 1280x720 and 1920x1080 and for the full and slow-link
# quality presets runs one load generator session orbiting at 30 commands/s (the cycle script: the lens opened,
# steered and closed while the camera swings), once without pauses (interacting: interactive frames only) and once
# pausing 2 s after every 30 commands (a still frame follows each pause). Prints one line per run (frames/s,
# Mbit/s, bytes per interactive and per still frame) and leaves the load generator's JSON in OUT_DIR.
# usage: bench/loadgen/run_bandwidth.sh BUILD_DIR OUT_DIR [SECONDS] [PORT] [SERVE_OPTIONS...]
# (SERVE_OPTIONS default to --backend cpu, with the default 256^3 demo bag)
set -euo pipefail
source "$(dirname "$0")/serve_lib.sh"
build=${1:?build dir}
out=${2:?output dir}
seconds=${3:-20}
port=${4:-18090}
shift $(($# < 4 ? $# : 4))
serveOptions=("$@")
[ ${#serveOptions[@]} -eq 0 ] && serveOptions=(--backend cpu)
mkdir -p "$out"
startServer "$build" "$out/serve.log" --port "$port" --log-level warn "${serveOptions[@]}"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
printf '%-10s %-10s %-11s %8s %9s %14s %12s %9s\n' size preset input frames/s Mbit/s "interactive B" "still B" "p50 ms"
for size in 1280x720 1920x1080; do
  for preset in full slow-link; do
    for input in interacting pausing; do
      pause=0
      [ "$input" = pausing ] && pause=30
      json="$out/$size-$preset-$input.json"
      "$build/bench/loadgen/unveil_loadgen" --port "$port" --duration "$seconds" --rate 30 \
        --width "${size%x*}" --height "${size#*x}" --quality "$preset" --pause-every "$pause" --out "$json" > /dev/null
      python3 - "$json" "$size" "$preset" "$input" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
t = d["total"]
print(f"{sys.argv[2]:<10} {sys.argv[3]:<10} {sys.argv[4]:<11} {t['framesPerSecond']:8.1f} {t['megabitsPerSecond']:9.2f} "
      f"{t['interactiveBytesPerFrame']:14.0f} {t['stillBytesPerFrame']:12.0f} {d['latencyMs']['p50']:9.1f}")
EOF
    done
  done
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
