#!/usr/bin/env bash
# A short device call (about 200 s at most) for when little device time is left: the lens path's CPU/GPU parity
# and the GPU parity tests, TIP compositing on the card (bit for bit against the CPU, and timed at 512^3), the lens
# path search on the card. Logs to $OUT like bench/gpu/all_session.sh.
set -uo pipefail
gpu=${GPU_DIR:-.gpu}
export LD_LIBRARY_PATH=/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
out=${OUT:-/tmp/unveil-gpu-out}
mkdir -p "$out"
export UNVEIL_SHARED_DATA_DIR=$PWD/$gpu/data
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv,noheader | tee "$out/card.txt"
echo "== parity at $SECONDS s"
timeout ${PARITY_S:-80} bash "$gpu/run" unveil_gpu_tests --gtest_filter='GpuLensPath*:GpuParity*:GpuBounded*' > "$out/gpu_tests.log" 2>&1
grep -E "^\[  (PASSED|FAILED|SKIPPED) |^\[       OK|Failure" "$out/gpu_tests.log" | cut -c1-150
echo "== TIP on the card at $SECONDS s"
timeout ${TIP_S:-60} bash "$gpu/run" unveil_tip_gpu_tests > "$out/tip_gpu_tests.log" 2>&1
grep -E "^\[  (PASSED|FAILED|SKIPPED) |^\[       OK|Failure|ms" "$out/tip_gpu_tests.log" | cut -c1-200 | head -20
echo "== lens path search on the card at $SECONDS s"
timeout ${LENS_S:-50} bash "$gpu/run" unveil_lens_bench gpu --repeats 5 > "$out/lens-gpu.txt" 2>&1; tail -25 "$out/lens-gpu.txt"
echo "== done at $SECONDS s"
