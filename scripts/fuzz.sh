#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, in build-fuzz/) when needed, then runs one target, or each in turn, for SECONDS.
# Usage: scripts/fuzz.sh TARGET|all SECONDS [more libFuzzer flags]
#   UNVEIL_FUZZ_FRESH=1   start from the committed seeds alone (fuzz/corpus/TARGET) in a throw-away folder (CI);
#                         otherwise new inputs accumulate in build-fuzz/corpus/TARGET across runs (campaigns)
#   UNVEIL_FUZZ_SEED=N    libFuzzer's random seed (default: chosen by libFuzzer)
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
else
  cmake --build "$build_dir" --target "fuzz_$target"
  targets=$target
fi

mkdir -p "$build_dir/artifacts"
failed=""
for t in $targets; do
  seeds="fuzz/corpus/$t"
  if [ "${UNVEIL_FUZZ_FRESH:-0}" = 1 ]; then
    work=$(mktemp -d "${TMPDIR:-/tmp}/unveil-fuzz-corpus-XXXXXX")
  else
    work="$build_dir/corpus/$t"
    mkdir -p "$work"
  fi
  flags=(-max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1
         -artifact_prefix="$build_dir/artifacts/$t-")
  [ -f "fuzz/dict/$t.dict" ] && flags+=(-dict="fuzz/dict/$t.dict")
  [ -n "${UNVEIL_FUZZ_SEED:-}" ] && flags+=(-seed="$UNVEIL_FUZZ_SEED")
  echo "== fuzz_$t for ${seconds}s (corpus $work, seeds $seeds)"
  if ! "$build_dir/fuzz/fuzz_$t" "${flags[@]}" "$@" "$work" "$seeds"; then
    failed="$failed $t"
  fi
  [ "${UNVEIL_FUZZ_FRESH:-0}" = 1 ] && rm -rf "$work"
done
if [ -n "$failed" ]; then
  echo "fuzzing found problems in:$failed (inputs in $build_dir/artifacts/)" >&2
  exit 1
fi
