#!/usr/bin/env bash
# Runs on the GPU machine from the repository root (bundle carried in .gpu-tip/, made by bench/tip/prepare_gpu.sh):
# the TIP GPU tests (CUDA against the CPU, bit for bit), then compositing into a 512^3 bag on the GPU and on the
# CPU, all cores and two cores (taskset), writing logs to $OUT.
set -uo pipefail
gpu=.gpu-tip
export LD_LIBRARY_PATH=/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
out=${OUT:-/tmp/unveil-tip-gpu-out}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/card.txt"
nproc | tee "$out/cores.txt"
bash "$gpu/run" unveil_tip_gpu_tests 2>&1 | tee "$out/tip-gpu-tests.log" | grep -E "OK|FAILED|PASSED|512|differ|Failure"
bash "$gpu/run" unveil_tip_composite_bench --runs 7 2>&1 | tee "$out/composite-all-cores.log"
taskset -c 0,1 bash "$gpu/run" unveil_tip_composite_bench --runs 7 --threads 2 2>&1 | tee "$out/composite-two-cores.log"
