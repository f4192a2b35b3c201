#!/usr/bin/env bash
# Before and after on one machine: two builds of `unveil` measured in turn (old, new, new, old, ... so that drift in
# the machine's load falls on both), each run a screening round (run_screening.sh: bag.next and bag.decide latency),
# one orbiting WebSocket session on the demo bag (command-to-frame time, frames/s) and one REST caller (render round
# trip), every run with its build's own load generator. Prints one line per run, the medians and new/old ratios.
# usage: bench/loadgen/run_before_after.sh OLD_BUILD NEW_BUILD OUT_DIR [ROUNDS] [PORT]
# Settings (environment): SCREENERS 4, BAGS 48, BAG_SECONDS 1, SIZE 64 (scans SIZE^3), DEMO_SIZE 256,
# SECONDS_EACH 20 (the session's and the REST caller's seconds of load), WIDTH 640, HEIGHT 480, PARTS "screening
# session rest" (which of the three each run measures).
set -euo pipefail
here=$(dirname "$0")
old=${1:?old build dir}
new=${2:?new build dir}
out=${3:?output dir}
rounds=${4:-2}
port=${5:-18150}
screeners=${SCREENERS:-4}
bags=${BAGS:-48}
bagSeconds=${BAG_SECONDS:-1}
demo=${DEMO_SIZE:-256}
seconds=${SECONDS_EACH:-20}
width=${WIDTH:-640}
height=${HEIGHT:-480}
parts=" ${PARTS:-screening session rest} "
mkdir -p "$out"
server=""
stopDemo() {
  if [ -n "$server" ]; then
    kill -TERM "$server" 2>/dev/null || true
    wait "$server" 2>/dev/null || true
    server=""
  fi
}
trap stopDemo EXIT

measure() {  # measure SIDE BUILD RUN_DIR
  local side=$1 build=$2 dir=$3
  mkdir -p "$dir"
  echo "$side load before: $(cut -d' ' -f1-3 /proc/loadavg)" > "$dir/load.txt"
  if [[ $parts == *" screening "* ]]; then
    # One side's failed screening run must not lose the other side's: its scratch folder is kept inside the run's
    # (removed here whatever happened) and its results are read from its files.
    mkdir -p "$dir/tmp"
    TMPDIR="$dir/tmp" SIZE=${SIZE:-64} DURATION=300 "$here/run_screening.sh" "$build" "$dir/screening" cpu "$screeners" \
      "$bags" "$bagSeconds" "$port" > "$dir/screening.txt" 2>&1 || true
    rm -rf "$dir/tmp"
  fi
  if [[ $parts == *" session "* || $parts == *" rest "* ]]; then
    # A fresh store of its own: the default state folder is the user's, and the two builds' schemas may differ.
    mkdir -p "$dir/state"
    "$build/app/unveil" serve --backend cpu --port "$port" --demo-size "$demo" --log-level warn --state-dir "$dir/state" \
      > "$dir/serve.log" 2>&1 &
    server=$!
    for _ in $(seq 1 1200); do  # the demo bag is made at start: up to two minutes on a busy machine
      grep -q "serving" "$dir/serve.log" && break
      sleep 0.1
    done
    if [[ $parts == *" session "* ]]; then
      "$build/bench/loadgen/unveil_loadgen" --port "$port" --clients 1 --duration "$seconds" --rate 30 --width "$width" \
        --height "$height" --out "$dir/session.json" > "$dir/session.txt" 2>&1
    fi
    if [[ $parts == *" rest "* ]]; then
      "$build/bench/loadgen/unveil_loadgen" --port "$port" --mode rest --clients 1 --duration "$seconds" \
        --width "$width" --height "$height" --out "$dir/rest.json" > "$dir/rest.txt" 2>&1
    fi
    stopDemo
    rm -rf "$dir/state"
  fi
  echo "$side load after: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$dir/load.txt"
}

run=0
for round in $(seq 1 "$rounds"); do
  if [ $((round % 2)) -eq 1 ]; then order="old new"; else order="new old"; fi
  for side in $order; do
    run=$((run + 1))
    if [ "$side" = old ]; then build=$old; else build=$new; fi
    echo "run $run: $side ($(date -u +%H:%M:%S) UTC, load $(cut -d' ' -f1 /proc/loadavg))"
    measure "$side" "$build" "$out/run$run-$side"
  done
done

python3 - "$out" <<'PY'
import glob, json, os, statistics, sys
out = sys.argv[1]

def load(d, name):
    path = os.path.join(d, name)
    return json.load(open(path)) if os.path.exists(path) else None

rows = []
for d in sorted(glob.glob(os.path.join(out, "run*-*")), key=lambda p: int(os.path.basename(p)[3:].split("-")[0])):
    row = {"run": os.path.basename(d), "side": d.rsplit("-", 1)[1]}
    scr, ses, rest = load(d, "screening/screening.json"), load(d, "session.json"), load(d, "rest.json")
    if scr:
        s = scr["screening"]
        text = open(os.path.join(d, "screening.txt")).read()
        row.update({"next p50": s["claimMs"]["p50"], "next p99": s["claimMs"]["p99"],
                    "decide p50": s["decideMs"]["p50"], "decide p99": s["decideMs"]["p99"],
                    "first frame p50": s["nextToFirstFrameMs"]["p50"], "first frame p99": s["nextToFirstFrameMs"]["p99"],
                    "bags/min": s["decisionsPerMinute"], "screening fps": scr["total"]["framesPerSecondPerClient"],
                    "decisions": s["decisions"],
                    "decided once, audit ok": "audit chain: ok" in text and '"allDecidedOnce": true' in text})
    if ses:
        row.update({"frame p50": ses["latencyMs"]["p50"], "frame p95": ses["latencyMs"]["p95"],
                    "frame p99": ses["latencyMs"]["p99"], "frames/s": ses["total"]["framesPerSecond"]})
    if rest:
        row.update({"rest p50": rest["latencyMs"]["p50"], "rest p99": rest["latencyMs"]["p99"],
                    "rest/s": rest["total"]["framesPerSecond"]})
    row["errors"] = sum(x["total"]["errors"] for x in (scr, ses, rest) if x)
    rows.append(row)
keys = []
for r in rows:
    keys += [k for k in r if k not in keys and k not in ("run", "side")]
cell = lambda v: "-" if v is None else ("yes" if v is True else "NO" if v is False else
                                        f"{v:.1f}" if isinstance(v, float) else str(v))
print("| run | side | " + " | ".join(keys) + " |")
print("|" + " --- |" * (len(keys) + 2))
for r in rows:
    print(f"| {r['run']} | {r['side']} | " + " | ".join(cell(r.get(k)) for k in keys) + " |")
numeric = [k for k in keys if all(isinstance(r.get(k), (int, float)) and not isinstance(r.get(k), bool) for r in rows)]
median = {side: {k: statistics.median([r[k] for r in rows if r["side"] == side]) for k in numeric}
          for side in ("old", "new")}
for side in ("old", "new"):
    print(f"| median | {side} | " + " | ".join(cell(median[side].get(k)) for k in keys) + " |")
print("| new/old | | " + " | ".join(f"{median['new'][k] / median['old'][k]:.3f}" if k in numeric and median["old"][k]
                                     else "-" for k in keys) + " |")
json.dump({"runs": rows, "median": median}, open(os.path.join(out, "summary.json"), "w"), indent=1)
PY
