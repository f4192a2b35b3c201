#!/usr/bin/env bash
# Builds the CUDA programs here (nvcc, sm_90, Release, in build-cuda/) and bundles them with bench/gpu/prepare_all.sh
# into .gpu/ (GPU_DIR); then call the device tool with carry [".gpu"] and: bash bench/gpu/call.sh (named parts), or
# bash bench/gpu/server_session.sh (the server under load with several worker settings).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
cmake -S . -B build-cuda -G Ninja -DCMAKE_CUDA_ARCHITECTURES=90 -DCMAKE_BUILD_TYPE=Release -DUNVEIL_BUILD_SERVER=ON
cmake --build build-cuda -j"$(nproc)" --target unveil_gpu_tests unveil_tip_gpu_tests unveil_vector_gpu_tests \
  unveil_render_bench unveil_lens_bench unveil_tip_composite_bench unveil unveil_loadgen unveil_next_bag_bench
exec bash bench/gpu/prepare_all.sh build-cuda
