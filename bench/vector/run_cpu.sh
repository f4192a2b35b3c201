#!/usr/bin/env bash
# CPU rasterisation benchmark: every path against point count and grid size, then the 10^7-point 500^3 target,
# as Markdown rows (wall s, process CPU s, 1-minute load average at the end of the run) on stdout.
set -euo pipefail
bench=${1:-build-vec/bench/vector/unveil_vector_bench}
echo "| points | grid | R | method | device | samples | wall s | process CPU s | load |"
echo "|---|---|---|---|---|---|---|---|---|"
for p in 1e5 1e6 1e7; do
  for g in 128 256 512; do
    for m in splat separable fft; do "$bench" "$p" "$g" "$m" 3 cpu 2>/dev/null; done
  done
done
for m in separable fft auto; do "$bench" 1e7 500 "$m" 3 cpu 2>&1; done
# A wide kernel, where the FFT's cost does not grow with the radius.
for m in separable fft auto; do "$bench" 1e6 256 "$m" 12 cpu 2>/dev/null; done
