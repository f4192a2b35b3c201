#!/usr/bin/env bash
# Runs on the GPU machine from the repository root (bundle carried in .gpu/): the GPU tests, then every GPU
# benchmark, writing JSON lines and test artefacts to $OUT. Prepared here by bench/gpu/prepare.sh.
set -uo pipefail
gpu=${GPU_DIR:-.gpu}
export LD_LIBRARY_PATH=/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
out=${OUT:-/tmp/unveil-gpu-out}
mkdir -p "$out"
export UNVEIL_SHARED_DATA_DIR=$PWD/$gpu/data
mkdir -p /work/main/build-cuda/test-artifacts
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv,noheader | tee "$out/card.txt"
# The hand-written nvJPEG declarations against the real header.
g++ -std=c++20 -I/usr/local/cuda/include -I. tools/nvjpeg_abi_check.cpp -o /tmp/nvjpeg_abi_check && /tmp/nvjpeg_abi_check
UNVEIL_NVJPEG_LIBRARY=none bash "$gpu/run" unveil_gpu_tests --gtest_filter="GpuJpeg*" 2>&1 | tee "$out/gpu-tests-nojpeg.log" | grep -E "OK|FAILED|quality" 
bash "$gpu/run" unveil_gpu_tests 2>&1 | tee "$out/gpu-tests.log" | grep -E "OK|FAILED|max channel|quality|Failure|rror" | head -40
cp /work/main/build-cuda/test-artifacts/*.png "$out/" 2>/dev/null
for g in central precomputed; do
  bash "$gpu/run" unveil_render_bench --backend cuda --volume demo:512 --sizes 1920x1080,1280x720 --frames 30 \
    --gradients "$g" > "$out/bench512-$g.jsonl"
done
bash "$gpu/run" unveil_render_bench --backend cuda --volume demo:256 --sizes 1920x1080,1280x720 --frames 30 \
  > "$out/bench256-central.jsonl"
for enc in nvjpeg none; do
  env $([ "$enc" = none ] && echo UNVEIL_NVJPEG_LIBRARY=none) bash "$gpu/run" unveil_render_bench \
    --backend cuda --volume demo:512 --sizes 1920x1080,1280x720 --frames 30 --lens both --shading on --skipping on \
    --jpeg on > "$out/jpeg512-$enc.jsonl"
done
python3 - "$out" <<'PY'
import json, sys, glob, os
for path in sorted(glob.glob(os.path.join(sys.argv[1], "*.jsonl"))):
    for line in open(path):
        r = json.loads(line)
        if r["kind"] != "frame":
            continue
        print(os.path.basename(path), f'{r["width"]}x{r["height"]}', "lens" if r["lens"] else "-",
              "shade" if r["shading"] else "-", "skip" if r["skipping"] else "-",
              f'{r["medianMs"]:.3f} ms', f'{r["gfetchesPerSecond"]:.0f} Gfetch/s',
              f'{100 * r.get("fractionOfCeiling", 0):.0f}%', json.dumps(r.get("jpeg", "")))
PY
