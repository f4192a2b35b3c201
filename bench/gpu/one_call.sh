#!/usr/bin/env bash
# One device call of at most CALL_SECONDS (default 580), parts in order of what the open work needs, each only
# while time is left for it: screening under load (a 512^3 bag from disk and loaded ahead, 32 screeners on 128^3
# bags), threat compositing on the card (the TIP tests, which time it at 512^3), bounded work and parity on the
# card, fairness beside four 8K REST renders, clients that stop reading beside healthy ones, the other GPU tests,
# then a soak for the time left. TIP_FIRST=1 puts the compositing first (for a short call); SCREENING_ROWS as in
# all_session.sh
# (at least SOAK_MIN_SECONDS, default 180). Output as bench/gpu/all_session.sh writes it. The loader fuzz targets
# run on the machine's cores 8 to 15 meanwhile (bench/gpu/fuzz_beside.sh), and stop before the call ends.
set -uo pipefail
call=${CALL_SECONDS:-580}
source "$(dirname "$0")/call_lib.sh"
bash bench/gpu/fuzz_beside.sh start $((call - 30))
if [ "${TIP_FIRST:-0}" = 1 ]; then run 30 90 tests GPU_TESTS=unveil_tip_gpu_tests | tail -12; fi
run 60 200 screening SCREENING_ROWS="${SCREENING_ROWS:-1 6 2 512 0,1 6 2 512 2,32 128 1 128 2}" | tail -12
if [ "${TIP_FIRST:-0}" != 1 ]; then run 30 90 tests GPU_TESTS=unveil_tip_gpu_tests | tail -12; fi
run 30 100 tests GPU_TESTS=unveil_gpu_tests GPU_TEST_FILTER="GpuBounded*:GpuParity*" | tail -20
run 60 110 server | tail -16
run 100 200 stalled STALLED_ROW="48 16 45" | tail -20
run 40 150 tests GPU_TESTS="unveil_gpu_tests unveil_vector_gpu_tests" GPU_TEST_FILTER="-GpuBounded*:GpuParity*" | tail -30
left=$((call - SECONDS - 150))
if [ "$left" -ge "${SOAK_MIN_SECONDS:-180}" ]; then
  run 60 $((left + 140)) soak SOAK_SECONDS="$left" | tail -40
else
  echo "== soak skipped at $SECONDS s ($left s left for it)"
fi
FUZZ_WAIT=0 bash bench/gpu/fuzz_beside.sh collect
echo "== call done at $SECONDS s"
