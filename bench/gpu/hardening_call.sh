#!/usr/bin/env bash
# What the hardening work still needs from a card, in two device calls made back to back (the second within the
# machine's warm time after the first). PHASE=1 measures fairness beside four 8K REST renders, 48 healthy sessions
# beside 16 that stop reading, bounded work and parity on the card, then starts the soak of SOAK_SESSIONS (64)
# sessions with the lens for SOAK_SECONDS (600), which runs on past the call, and waits out the call. PHASE=2 waits
# for the soak, collects it, and times TIP compositing on the card with the time left. Each call runs for at most
# CALL_SECONDS (default 570). The loader fuzz targets run on the machine's cores 8 to 15 during both
# (bench/gpu/fuzz_beside.sh). Output as bench/gpu/all_session.sh writes it.
set -uo pipefail
call=${CALL_SECONDS:-570}
phase=${PHASE:-1}
case "$phase" in 1 | 2) ;; *) echo "PHASE is 1 or 2, not $phase" >&2; exit 2 ;; esac
source "$(dirname "$0")/call_lib.sh"
bash bench/gpu/fuzz_beside.sh start $((call - 30))
if [ "$phase" = 1 ]; then
  run 60 200 server | tail -16
  run 100 200 stalled STALLED_ROW="48 16 45" | tail -20
  run 30 100 tests GPU_TESTS=unveil_gpu_tests GPU_TEST_FILTER="GpuBounded*:GpuParity*" | tail -20
  # The soak needs the card alone: it starts once everything else is done and outlives this call, or with
  # SOAK_IN_CALL=1 (when no second call can follow) runs within it for the time left.
  if [ "${SOAK_IN_CALL:-0}" = 1 ]; then
    left=$((call - SECONDS - 120))
    if [ "$left" -ge 60 ]; then
      run 60 $((left + 110)) soak SOAK_SECONDS="$left" SOAK_SESSIONS="${SOAK_SESSIONS:-64}" | tail -40
    else
      echo "== soak skipped at $SECONDS s ($left s left for it)"
    fi
  else
    run 10 60 soak-start SOAK_SECONDS="${SOAK_SECONDS:-600}" SOAK_SESSIONS="${SOAK_SESSIONS:-64}" | tail -8
    echo "== soak running from $SECONDS s"
    while [ $((SECONDS + 40)) -lt "$call" ]; do sleep 5; done
  fi
else
  run 10 "$call" soak-collect SOAK_WAIT=$((call - 40)) | tail -60
  run 30 90 tests GPU_TESTS=unveil_tip_gpu_tests | tail -12
fi
FUZZ_WAIT=0 bash bench/gpu/fuzz_beside.sh collect
echo "== call done at $SECONDS s"
