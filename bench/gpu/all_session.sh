#!/usr/bin/env bash
# The back end of bench/gpu/call.sh (its tests, render, screening, server, stalled, soak and ab parts). Runs on the
# GPU machine from the repository root (bundle in .gpu/, made by bench/gpu/prepare_all.sh): every GPU
# test, the lens path solve on the card, threat compositing, the renderer at 1080p and 8K (one launch against
# launch slices), then the server: a session's frame rate alone and beside four 8K REST renders. Logs to $OUT.
# PART=tests|bench|server runs one part (default all; GPU_TESTS names the test programs, GPU_TEST_FILTER picks tests); PART=ab, screening,
# stalled, soak, soak-start and soak-collect run only when named: the renderer against the bundled
# unveil_render_bench_before (prepare_all.sh's AB_BENCH), screening under load (bench/loadgen/run_screening.sh,
# after unveil_next_bag_bench: NEXT_BAGS scans from disk, each step timed),
# clients that stop reading beside healthy ones (STALLED_ROW), a soak within the call, and a soak left running
# between calls (SOAK_SECONDS, SOAK_SESSIONS; soak-collect waits up to SOAK_WAIT seconds for it).
set -uo pipefail
gpu=${GPU_DIR:-.gpu}
part=${PART:-all}
export LD_LIBRARY_PATH=/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
out=${OUT:-/tmp/unveil-gpu-out}
mkdir -p "$out"
export UNVEIL_SHARED_DATA_DIR=$PWD/$gpu/data
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv,noheader | tee "$out/card.txt"
start=$SECONDS
stamp() { echo "== $1 at $((SECONDS - start)) s"; }
if [ "$part" = all ] || [ "$part" = tests ]; then
  for t in ${GPU_TESTS:-unveil_gpu_tests unveil_tip_gpu_tests unveil_vector_gpu_tests}; do
    stamp "$t"
    filter=()
    [ -n "${GPU_TEST_FILTER:-}" ] && filter=(--gtest_filter="$GPU_TEST_FILTER")
    timeout 240 bash "$gpu/run" "$t" "${filter[@]}" > "$out/$t.log" 2>&1
    grep -E "^\[  (PASSED|FAILED|SKIPPED) |tests ran" "$out/$t.log"
    grep -E "FAILED|Failure" "$out/$t.log" | head -20
  done
fi
if [ "$part" = all ] || [ "$part" = bench ]; then
  stamp "lens path on the card"
  timeout 120 bash "$gpu/run" unveil_lens_bench gpu --repeats 7 > "$out/lens-gpu.txt" 2>&1; tail -25 "$out/lens-gpu.txt"
  stamp "compositing"
  timeout 120 bash "$gpu/run" unveil_tip_composite_bench --runs 7 > "$out/composite.txt" 2>&1; tail -12 "$out/composite.txt"
  stamp "renderer"
  timeout 180 bash "$gpu/run" unveil_render_bench --backend cuda --volume demo:512 --sizes 1920x1080,1280x720,7680x4320 \
    --frames 10 --lens both --shading on --skipping on --jpeg on > "$out/render512.jsonl" 2> "$out/render512.err"
  python3 - "$out/render512.jsonl" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    if r.get("kind") != "frame":
        continue
    print(f'{r["width"]}x{r["height"]}', "lens" if r["lens"] else "-", f'{r["medianMs"]:.3f} ms kernel median',
          f'wall {r.get("wallMsPerFrame", 0):.3f} ms', json.dumps(r.get("jpeg", "")))
PY
fi
source "$(dirname "$0")/bundle_tree.sh"
if [ "$part" = ab ]; then
  stamp "renderer A/B"
  # A and B in turn, three rounds, so that clock or thermal drift falls on both alike.
  for round in $(seq 1 "${AB_ROUNDS:-3}"); do
    for variant in before head; do
      program=unveil_render_bench
      [ "$variant" = before ] && program=unveil_render_bench_before
      timeout 120 bash "$gpu/run" "$program" --backend cuda --volume demo:512 --sizes "${AB_SIZES:-1920x1080,1280x720,7680x4320}" \
        --frames 10 --lens both --shading on --skipping on --jpeg off > "$out/ab-$variant-$round.jsonl" 2> /dev/null
      python3 - "$out/ab-$variant-$round.jsonl" "$variant" "$round" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    if r.get("kind") == "frame":
        print(sys.argv[2], sys.argv[3], f'{r["width"]}x{r["height"]}', "lens" if r["lens"] else "-",
              f'{r["medianMs"]:.3f} ms kernel median', f'samples {r["samples"]}', f'image {r.get("imageFnv1a64", "-")}')
PY
    done
  done
fi
if [ "$part" = screening ]; then
  makeBuildTree
  # "Next bag" from disk without the network, each step timed (decode in the child, registration, the upload, the
  # first frame), on the card: NEXT_BAGS scans of 512^3 (default 12).
  stamp "next bag from disk: ${NEXT_BAGS:-12} bags of 512^3, steps timed"
  if tar -tzf "$gpu/bundle.tar.gz" bin/unveil_next_bag_bench > /dev/null 2>&1; then
    timeout 300 bash "$gpu/run" unveil_next_bag_bench --backend cuda --bags "${NEXT_BAGS:-12}" > "$out/next-bag.txt" 2>&1 ||
      echo "unveil_next_bag_bench failed"
    tail -1 "$out/next-bag.txt"
  else
    echo "the bundle has no unveil_next_bag_bench (bench/gpu/prepare.sh builds it)"
  fi
  # Rows (SCREENING_ROWS): screeners, bags, bag seconds, scan size, bags loaded ahead.
  rows=${SCREENING_ROWS:-"1 12 2 128 0,1 12 2 128 2,16 64 3 128 2,32 128 1 128 2,1 6 2 512 0,1 6 2 512 2"}
  IFS=, read -ra rowList <<< "$rows"
  for row in "${rowList[@]}"; do
    set -- $row
    stamp "screening: $1 screeners, $2 bags of $4^3, $3 s each, prefetch $5"
    dir="$out/screening-$1-$4-$5"
    SIZE=$4 DURATION=100 SERVE_ARGS="--prefetch-bags $5" timeout 170 \
      bash bench/loadgen/run_screening.sh "$bin" "$dir" cuda "$1" "$2" "$3" > "$dir.txt" 2>&1
    python3 - "$dir/screening.json" <<'PY' || tail -5 "$dir.txt"
import json, sys
r = json.load(open(sys.argv[1]))
print(json.dumps({k: r[k] for k in r if k != "perClient"})[:1500])
PY
  done
fi
if [ "$part" = stalled ]; then
  makeBuildTree
  # Clients that stop reading beside healthy ones (STALLED_ROW: healthy, stalled, seconds per phase).
  set -- ${STALLED_ROW:-48 16 45}
  stamp "stalled: $1 healthy sessions, then beside $2 that stop reading, $3 s each"
  mkdir -p "$out/stalled"
  timeout $((2 * $3 + 90)) bash bench/loadgen/run_stalled.sh "$bin" "$out/stalled" cuda "$1" "$2" "$3" 512 \
    > "$out/stalled.txt" 2>&1
  tail -20 "$out/stalled.txt"
fi
if [ "$part" = soak ]; then
  makeBuildTree
  stamp "soak: ${SOAK_SESSIONS:-64} sessions for ${SOAK_SECONDS:-600} s"
  mkdir -p "$out/soak"
  timeout $((${SOAK_SECONDS:-600} + 120)) bash bench/loadgen/run_soak.sh "$bin" "$out/soak" cuda "${SOAK_SESSIONS:-64}" \
    "${SOAK_SECONDS:-600}" 512 > "$out/soak.txt" 2>&1
  tail -40 "$out/soak.txt"
fi
if [ "$part" = soak-start ]; then
  makeBuildTree
  rm -rf /tmp/unveil-soak; mkdir -p /tmp/unveil-soak
  setsid nohup bash bench/loadgen/run_soak.sh "$bin" /tmp/unveil-soak cuda "${SOAK_SESSIONS:-64}" \
    "${SOAK_SECONDS:-600}" 512 > /tmp/unveil-soak/soak.txt 2>&1 < /dev/null &
  sleep 5
  echo "soak started"; cat /tmp/unveil-soak/soak.txt
fi
if [ "$part" = soak-collect ] && [ ! -f /tmp/unveil-soak/soak.txt ]; then
  # A fresh machine (the one that started the soak went back): nothing to wait for.
  echo "== no soak was started on this machine"
elif [ "$part" = soak-collect ]; then
  stamp "waiting for the soak"
  for _ in $(seq 1 "${SOAK_WAIT:-560}"); do
    grep -q flatWithin5Percent /tmp/unveil-soak/soak.txt 2>/dev/null && break
    sleep 1
  done
  cp -r /tmp/unveil-soak "$out/soak"
  cat /tmp/unveil-soak/memory.tsv; tail -40 /tmp/unveil-soak/soak.txt
fi
if [ "$part" = all ] || [ "$part" = server ]; then
  stamp "fairness"
  mkdir -p "$out/fair"
  makeBuildTree
  timeout 200 bash bench/loadgen/run_fairness.sh "$bin" "$out/fair" cuda 512 20 > "$out/fairness.txt" 2>&1
  cat "$out/fairness.txt"
  if [ -n "${SOAK_SECONDS:-}" ]; then
    stamp "soak"
    mkdir -p "$out/soak"
    timeout $((SOAK_SECONDS + 120)) bash bench/loadgen/run_soak.sh "$bin" "$out/soak" cuda "${SOAK_SESSIONS:-64}" \
      "$SOAK_SECONDS" 512 > "$out/soak.txt" 2>&1
    tail -40 "$out/soak.txt"
  fi
fi
stamp "done"
