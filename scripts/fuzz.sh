#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, in build-fuzz/) when needed, then runs one target, or all of them (one per
# core at a time, UNVEIL_FUZZ_JOBS), each for SECONDS.
# Usage: scripts/fuzz.sh TARGET|all SECONDS [more libFuzzer flags]
#   UNVEIL_FUZZ_FRESH=1   start from the committed seeds alone (fuzz/corpus/TARGET) in a throw-away folder (CI);
#                         otherwise new inputs accumulate in build-fuzz/corpus/TARGET across runs (campaigns)
#   UNVEIL_FUZZ_SEED=N    libFuzzer's random seed (default: chosen by libFuzzer)
#   UNVEIL_FUZZ_RUNS=N    stop each target after N inputs (SECONDS stays the cap): with a seed, the same inputs on
#                         every machine, so a run that passes here passes in CI
# Crashes, leaks, timeouts and oversized allocations leave their input in build-fuzz/artifacts/ and fail the run.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 2 ]; then
  echo "usage: $0 TARGET|all SECONDS [libFuzzer flags]" >&2
  exit 2
fi
target=$1
seconds=$2
shift 2
build_dir=${UNVEIL_FUZZ_BUILD_DIR:-build-fuzz}

if [ ! -f "$build_dir/build.ninja" ]; then
  launcher=""
  command -v ccache >/dev/null 2>&1 && launcher="-DCMAKE_CXX_COMPILER_LAUNCHER=ccache"
  CC=clang CXX=clang++ cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUNVEIL_FUZZ=ON \
    -DUNVEIL_WITH_CUDA=OFF -DUNVEIL_BUILD_SERVER=OFF $launcher ${UNVEIL_FUZZ_CMAKE_ARGS:-}
fi
if [ "$target" = all ]; then
  cmake --build "$build_dir" --target unveil_fuzzers
  targets=$(cd "$build_dir/fuzz" && ls fuzz_* | sed 's/^fuzz_//' | sort)
  # UNVEIL_FUZZ_SKIP: targets left out of "all" (space-separated), for an open finding that fuzz/findings/ holds.
  for skip in ${UNVEIL_FUZZ_SKIP:-}; do targets=$(printf '%s\n' $targets | grep -vx "$skip" || true); done
else
  cmake --build "$build_dir" --target "fuzz_$target"
  targets=$target
fi

mkdir -p "$build_dir/artifacts" "$build_dir/logs"
# Targets run side by side, UNVEIL_FUZZ_JOBS at a time (default: one per core), each for the full SECONDS.
jobs=${UNVEIL_FUZZ_JOBS:-$(nproc)}
run_one() {
  local t=$1 work
  shift
  local seeds="fuzz/corpus/$t"
  if [ "${UNVEIL_FUZZ_FRESH:-0}" = 1 ]; then
    work=$(mktemp -d "${TMPDIR:-/tmp}/unveil-fuzz-corpus-XXXXXX")
  else
    work="$build_dir/corpus/$t"
    mkdir -p "$work"
  fi
  local flags=(-max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1
               -artifact_prefix="$build_dir/artifacts/$t-")
  [ -f "fuzz/dict/$t.dict" ] && flags+=(-dict="fuzz/dict/$t.dict")
  [ -n "${UNVEIL_FUZZ_SEED:-}" ] && flags+=(-seed="$UNVEIL_FUZZ_SEED")
  [ -n "${UNVEIL_FUZZ_RUNS:-}" ] && flags+=(-runs="$UNVEIL_FUZZ_RUNS")
  local status=0
  "$build_dir/fuzz/fuzz_$t" "${flags[@]}" "$@" "$work" "$seeds" > "$build_dir/logs/$t.log" 2>&1 || status=$?
  [ "${UNVEIL_FUZZ_FRESH:-0}" = 1 ] && rm -rf "$work"
  return $status
}
failed=""
for t in $targets; do
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do sleep 0.5; done
  rm -f "$build_dir/logs/$t.status"
  ( status=0; run_one "$t" "$@" || status=$?; echo "$status" > "$build_dir/logs/$t.status" ) &
done
wait
for t in $targets; do
  if [ "$(cat "$build_dir/logs/$t.status" 2>/dev/null || echo 1)" = 0 ]; then
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$build_dir/logs/$t.log" | grep -o '[0-9]*$' || echo '?')
    echo "== fuzz_$t for ${seconds}s: ok, $runs runs"
  else
    echo "== fuzz_$t for ${seconds}s: FAILED; the end of its log:"
    tail -n 60 "$build_dir/logs/$t.log"
    failed="$failed $t"
  fi
done
if [ -n "$failed" ]; then
  echo "fuzzing found problems in:$failed (inputs in $build_dir/artifacts/, logs in $build_dir/logs/)" >&2
  exit 1
fi
