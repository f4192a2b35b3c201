#!/usr/bin/env bash
# Runs on the GPU machine from the repository root (bundle in .gpu-vec/, made by bench/gpu/vector_prepare.sh):
# the GPU rasteriser test, then unveil_vector_bench on the device for both device paths against point count and
# grid size, and the 10^7-point 500^3 target; CPU rows on the same machine for comparison. Output in $OUT.
set -uo pipefail
out=${OUT:-/tmp/unveil-gpu-out}
mkdir -p "$out"
# cuFFT from the machine's CUDA toolkit, else from the Python wheel.
for dir in /usr/local/cuda/lib64 /usr/local/cuda/targets/x86_64-linux/lib \
    $(python3 -c 'import nvidia.cufft, os; print(os.path.join(list(nvidia.cufft.__path__)[0], "lib"))' 2>/dev/null); do
  if ls "$dir"/libcufft.so* > /dev/null 2>&1; then export LD_LIBRARY_PATH="$dir${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"; break; fi
done
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv,noheader | tee "$out/card.txt"
nproc | sed 's/^/cpu cores: /' | tee -a "$out/card.txt"
bash .gpu-vec/run unveil_vector_gpu_tests 2>&1 | tee "$out/vector-gpu-tests.log" | grep -E "OK|FAILED|SKIP|max \||rror" | head -30
bench() { bash .gpu-vec/run unveil_vector_bench "$@" 2>> "$out/vector-bench-stages.log" | tee -a "$out/vector-bench.md"; }
echo "| points | grid | R | method | device | samples | wall s | process CPU s | load |" | tee "$out/vector-bench.md"
echo "|---|---|---|---|---|---|---|---|---|" | tee -a "$out/vector-bench.md"
# The target: three runs each (the first pays for CUDA context creation).
for m in separable fft; do echo "== 1e7 500 $m" >> "$out/vector-bench-stages.log"; bench 1e7 500 $m 3 cuda 3; done
for p in 1e5 1e6 1e7; do
  for g in 128 256 512; do
    for m in separable fft; do echo "== $p $g $m" >> "$out/vector-bench-stages.log"; bench $p $g $m 3 cuda 2; done
  done
done
# Wide kernel, where the FFT's cost does not grow with R.
for m in separable fft; do bench 1e6 256 $m 12 cuda 2; done
# The CPU paths on this machine's cores, same input.
for m in separable fft; do bench 1e7 500 $m 3 cpu 1; done
cat "$out/vector-bench-stages.log" | tail -80
