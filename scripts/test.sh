#!/usr/bin/env bash
# The one test command (README, .ci/run). Three parts, each timed:
#   main  installs the packages, builds (build/) and runs every test through ctest (GPU tests skip without a GPU);
#   asan  builds the unit and integration tests again with AddressSanitizer and UndefinedBehaviorSanitizer
#         (build-asan/, no CUDA, no benchmarks) and runs them, except the gpu, web and deploy labels;
#   fuzz  builds the libFuzzer targets (build-fuzz/, clang) and runs each on 12,000 inputs grown from its seed
#         corpus alone (seed 1; at most 180 s a target).
# UNVEIL_TEST_PARTS chooses parts (default "main asan fuzz"); arguments go to the main ctest run.
set -euo pipefail
cd "$(dirname "$0")/.."
parts=${UNVEIL_TEST_PARTS:-main asan fuzz}
jobs=$(nproc)
timings=()
has() { [[ " $parts " == *" $1 "* ]]; }
timed() {
  local name=$1 start=$SECONDS
  shift
  "$@"
  timings+=("$name: $((SECONDS - start)) s")
  echo "== $name took $((SECONDS - start)) s"
}

if has main; then
  # The web client's browser tests need node (Debian's when there is none) before CMake looks for it.
  if ! command -v node >/dev/null 2>&1; then
    sudo=""
    [ "$(id -u)" = "0" ] || sudo="sudo"
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nodejs npm
  fi
  timed "setup and build" scripts/setup.sh
  # playwright-core drives the system's chromium (scripts/packages.txt); it never downloads a browser.
  (cd tests/web && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)
  build_dir=${UNVEIL_BUILD_DIR:-build}
  timed "tests" ctest --test-dir "$build_dir" --output-on-failure -j"$jobs" "$@"
else
  # The other parts still need the packages.
  packages=$(grep -v '^#' scripts/packages.txt | tr '\n' ' ')
  dpkg -s $packages >/dev/null 2>&1 || { echo "missing packages: run scripts/setup.sh first" >&2; exit 1; }
fi

if has asan; then
  asan_dir=${UNVEIL_ASAN_BUILD_DIR:-build-asan}
  sanitize="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
  asan_build() {
    # -O1 with line tables: readable reports at a fraction of the compile time of -O2 -g; asserts stay on. The
    # transport's Beast templates at -O1 take half the build: they are compiled at -O0 (their speed is not tested).
    cmake -S . -B "$asan_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
      -DUNVEIL_WITH_CUDA=OFF -DUNVEIL_BUILD_BENCH=OFF -DCMAKE_CXX_FLAGS="$sanitize" \
      -DCMAKE_EXE_LINKER_FLAGS="$sanitize" -DCMAKE_SHARED_LINKER_FLAGS="$sanitize" \
      -DUNVEIL_TRANSPORT_CXX_FLAGS=-O0 ${UNVEIL_ASAN_CMAKE_ARGS:-}
    cmake --build "$asan_dir" -j"$jobs"
  }
  timed "sanitizer build" asan_build
  # Third-party leaks only (tests/sanitizers/lsan.supp says which); everything else fails the test.
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1}
  export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/sanitizers/lsan.supp:print_suppressions=0}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
  # The descriptor-exhaustion test is left out: the sanitizers' runtime needs descriptors of its own (to read
  # /proc/self/maps, to symbolize) and reports nonsense once the test has taken them all.
  timed "sanitizer tests" ctest --test-dir "$asan_dir" --output-on-failure -j"$jobs" -LE 'gpu|web|deploy' \
    -E 'AcceptLoopSurvivesRunningOutOfDescriptors'
fi

if has fuzz; then
  # A fixed seed and number of inputs: every machine tries the same inputs, so the test command's verdict does not
  # depend on the machine's speed. New inputs are the campaigns' work (fuzz/campaign.sh).
  timed "fuzz build and ${UNVEIL_FUZZ_RUNS:-12000} inputs per target" env UNVEIL_FUZZ_FRESH=1 UNVEIL_FUZZ_SEED=1 \
    UNVEIL_FUZZ_RUNS="${UNVEIL_FUZZ_RUNS:-12000}" scripts/fuzz.sh all 180
fi

printf 'timings:\n'
printf '  %s\n' "${timings[@]}"
