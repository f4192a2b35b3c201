#!/usr/bin/env bash
# Builds the TIP GPU test and the compositing benchmark with CUDA here (nvcc, sm_90) and bundles them into
# .gpu-tip/; then call the device tool with carry [".gpu-tip"] and: bash bench/tip/gpu_session.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
cmake -S . -B build-cuda -G Ninja -DCMAKE_CUDA_ARCHITECTURES=90 -DCMAKE_BUILD_TYPE=Release -DUNVEIL_BUILD_SERVER=OFF
cmake --build build-cuda -j2 --target unveil_tip_gpu_tests unveil_tip_composite_bench
../shared/tools/device-bundle -o .gpu-tip build-cuda/tests/gpu/unveil_tip_gpu_tests build-cuda/bench/tip/unveil_tip_composite_bench
du -h .gpu-tip/bundle.tar.gz
