#!/usr/bin/env bash
# Builds the CUDA programs here (nvcc, sm_90), bundles them with their libraries into .gpu/ and copies the test
# data the GPU run reads; then call the device tool with carry [".gpu"] and: bash bench/gpu/device_session.sh
# (GPU tests and renderer benchmarks) or bash bench/gpu/server_session.sh (the server under load).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
cmake -S . -B build-cuda -G Ninja -DCMAKE_CUDA_ARCHITECTURES=90 -DCMAKE_BUILD_TYPE=Release -DUNVEIL_BUILD_SERVER=ON
cmake --build build-cuda -j2 --target unveil_gpu_tests unveil_render_bench unveil unveil_loadgen
dir=${GPU_DIR:-.gpu}
../shared/tools/device-bundle -o "$dir" build-cuda/tests/gpu/unveil_gpu_tests build-cuda/bench/render/unveil_render_bench \
  build-cuda/app/unveil build-cuda/bench/loadgen/unveil_loadgen
# cuFFT (about 280 MB) is part of the toolkit on the GPU machine: load it from there (LD_LIBRARY_PATH set by the
# session scripts) instead of carrying it.
stage=$(mktemp -d)
tar -C "$stage" -xzf "$dir/bundle.tar.gz"
rm -f "$stage"/lib/libcufft*
tar -C "$stage" -czf "$dir/bundle.tar.gz" bin lib
rm -rf "$stage"
du -h "$dir/bundle.tar.gz"
mkdir -p "$dir/data/ct/vtk-js-datasets"
cp ../shared/data/ct/vtk-js-datasets/tooth.nrrd "$dir/data/ct/vtk-js-datasets/"
