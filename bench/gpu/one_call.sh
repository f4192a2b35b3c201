#!/usr/bin/env bash
# One device call of at most about 580 s, parts in order of need, each only while time is left for it: the GPU
# tests, the benchmarks (lens path, compositing, renderer), the renderer A/B (two rounds), screening (a 512^3 bag
# from disk and loaded ahead, 32 screeners on 128^3 bags), then fairness beside four 8K REST renders. Output as
# bench/gpu/all_session.sh writes it. The loader fuzz targets run on the machine's cores 8 to 15 meanwhile
# (bench/gpu/fuzz_beside.sh), and stop before the call ends.
set -uo pipefail
run() {  # run NEEDED_SECONDS LIMIT_SECONDS PART [VAR=VALUE...]
  local need=$1 limit=$2 part=$3
  shift 3
  if [ $((SECONDS + need)) -gt "${CALL_SECONDS:-580}" ]; then echo "== $part skipped at $SECONDS s"; return; fi
  env PART="$part" "$@" timeout "$limit" bash bench/gpu/all_session.sh 2>&1 | grep -v "^$"
}
bash bench/gpu/fuzz_beside.sh start $(( ${CALL_SECONDS:-580} - 30 ))
run 60 200 tests | tail -40
run 60 150 bench | tail -60
run 40 100 ab AB_ROUNDS=2 | tail -20
run 60 120 screening SCREENING_ROWS="1 6 2 512 0,1 6 2 512 2,32 128 1 128 2" | tail -12
run 60 110 server | tail -16
FUZZ_WAIT=0 bash bench/gpu/fuzz_beside.sh collect
echo "== call done at $SECONDS s"
