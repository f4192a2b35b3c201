#!/usr/bin/env bash
# Bundles every GPU test and benchmark of an existing CUDA build (BUILD_DIR, default build; sm_90 is the
# project's default architecture) into .gpu/, stripped of debug information so that the bundle stays small, with
# the test data the run reads; then call the device tool with carry [".gpu"] and: bash bench/gpu/call.sh
# usage: [AB_BENCH=PROGRAM] bench/gpu/prepare_all.sh [BUILD_DIR]
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
build=${1:-build}
dir=${GPU_DIR:-.gpu}
programs=(tests/gpu/unveil_gpu_tests tests/gpu/unveil_tip_gpu_tests tests/gpu/unveil_vector_gpu_tests
          bench/render/unveil_render_bench bench/lens/unveil_lens_bench bench/tip/unveil_tip_composite_bench
          app/unveil bench/loadgen/unveil_loadgen)
# The next-bag bench (the screening part) where the build has it (bench/gpu/prepare.sh builds it).
if [ -x "$build/bench/loaders/unveil_next_bag_bench" ]; then
  programs+=(bench/loaders/unveil_next_bag_bench)
else
  echo "prepare_all: no $build/bench/loaders/unveil_next_bag_bench; the screening part will skip it" >&2
fi
stripped=$(mktemp -d)
for p in "${programs[@]}"; do
  cp "$build/$p" "$stripped/"
  strip --strip-debug "$stripped/$(basename "$p")"
done
# AB_BENCH: an unveil_render_bench built from another tree, bundled as unveil_render_bench_before for PART=ab.
if [ -n "${AB_BENCH:-}" ]; then
  cp "$AB_BENCH" "$stripped/unveil_render_bench_before"
  strip --strip-debug "$stripped/unveil_render_bench_before"
fi
../shared/tools/device-bundle -o "$dir" "$stripped"/*
rm -rf "$stripped"
# cuFFT (about 280 MB) is part of the toolkit on the GPU machine: loaded from there (LD_LIBRARY_PATH).
stage=$(mktemp -d)
tar -C "$stage" -xzf "$dir/bundle.tar.gz"
rm -f "$stage"/lib/libcufft*
tar -C "$stage" -czf "$dir/bundle.tar.gz" bin lib
rm -rf "$stage"
du -h "$dir/bundle.tar.gz"
# The commit the bundle was built from, and whether the tree had changes beside it.
echo "commit $(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . ':!bench' ':!docs' ':!*.md' || echo ' with changes')" \
  > "$dir/commit.txt"
mkdir -p "$dir/data/ct/vtk-js-datasets"
cp ../shared/data/ct/vtk-js-datasets/tooth.nrrd "$dir/data/ct/vtk-js-datasets/"
# The `packed` part's bag: the shipped packing description of real scans as 800 x 512 x 512 voxels (0.8 x 1.0 x
# 0.69 mm, about 19 MB gzipped); PACKED=0 leaves it out when the carry's 64 MiB are needed for something else.
if [ "${PACKED:-1}" != 0 ]; then
  mkdir -p "$dir/data/packed"
  "$build/app/unveil" pack examples/packs/real-items-bag.json --out "$dir/data/packed/real-items-800.nrrd" \
    --dims 800,512,512 --max-voxels 209715200 --quiet
fi
# The wsclient part's WebSocket library: Debian's python3-websockets, pure Python, for a machine that has none.
if [ -d /usr/lib/python3/dist-packages/websockets ]; then
  mkdir -p "$dir/pylib"
  cp -r /usr/lib/python3/dist-packages/websockets "$dir/pylib/"
  rm -rf "$dir/pylib/websockets/__pycache__"
else
  echo "prepare_all: no python3-websockets here (apt-get install python3-websockets); the wsclient part will fail" >&2
fi
du -sh "$dir"
