#!/usr/bin/env bash
# Builds the CUDA programs here (nvcc, sm_90), bundles them with their libraries into .gpu/ and copies the test
# data the GPU run reads; then call the device tool with carry [".gpu"] and: bash bench/gpu/device_session.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
cmake -S . -B build-cuda -G Ninja -DCMAKE_CUDA_ARCHITECTURES=90 -DCMAKE_BUILD_TYPE=Release -DUNVEIL_BUILD_SERVER=OFF
cmake --build build-cuda -j"$(nproc)" --target unveil_gpu_tests unveil_render_bench unveil
../shared/tools/device-bundle build-cuda/tests/gpu/unveil_gpu_tests build-cuda/bench/render/unveil_render_bench \
  build-cuda/app/unveil
mkdir -p .gpu/data/ct/vtk-js-datasets
cp ../shared/data/ct/vtk-js-datasets/tooth.nrrd .gpu/data/ct/vtk-js-datasets/
