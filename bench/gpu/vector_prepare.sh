#!/usr/bin/env bash
# Builds the CUDA rasteriser test and benchmark here (nvcc, sm_90) and bundles them into .gpu-vec/ without cuFFT
# (300 MB; the GPU machine's CUDA toolkit has it). Then call the device tool with carry [".gpu-vec"] and:
#   bash bench/gpu/vector_session.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
build=${BUILD:-build-srv-cuda}
cmake -S . -B "$build" -G Ninja -DCMAKE_CUDA_ARCHITECTURES=90 -DCMAKE_BUILD_TYPE=Release
ninja -C "$build" -j2 unveil_vector_gpu_tests unveil_vector_bench
../shared/tools/device-bundle -o .gpu-vec "$build/tests/gpu/unveil_vector_gpu_tests" "$build/bench/vector/unveil_vector_bench"
stage=$(mktemp -d)
tar -C "$stage" -xzf .gpu-vec/bundle.tar.gz
rm -f "$stage"/lib/libcufft*
tar -C "$stage" -czf .gpu-vec/bundle.tar.gz bin lib
rm -rf "$stage"
du -h .gpu-vec/bundle.tar.gz
