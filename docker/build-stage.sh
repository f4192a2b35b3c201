#!/usr/bin/env bash
# The image's build stage: configures (CUDA when nvcc is there), builds, runs the CPU tests, installs to PREFIX.
# PREFIX gets bin/unveil, lib/ (the shared libraries it needs beyond the C runtime and CUDA), share/unveil/web.
set -euo pipefail
cd "$(dirname "$0")/.."
prefix=${1:?usage: build-stage.sh PREFIX}
with_cuda=${WITH_CUDA:-auto}
cuda_architectures=${CUDA_ARCHITECTURES:-80;90}
jobs=${BUILD_JOBS:-2}
run_tests=${RUN_TESTS:-1}
build_dir=${BUILD_DIR:-/tmp/unveil-build}
test_data_dir=${TEST_DATA_DIR:-$PWD/../shared/data}

nvcc=$(command -v nvcc || true)
[ -z "$nvcc" ] && [ -x /usr/local/cuda/bin/nvcc ] && nvcc=/usr/local/cuda/bin/nvcc
case "$with_cuda" in
  auto) [ -n "$nvcc" ] && with_cuda=on || with_cuda=off ;;
  on) [ -n "$nvcc" ] || { echo "build-stage.sh: WITH_CUDA=on but there is no nvcc in this image" >&2; exit 1; } ;;
  off) ;;
  *) echo "build-stage.sh: WITH_CUDA must be auto, on or off (got '$with_cuda')" >&2; exit 1 ;;
esac
cuda_args=(-DUNVEIL_WITH_CUDA=OFF)
if [ "$with_cuda" = on ]; then
  cuda_args=(-DUNVEIL_WITH_CUDA=ON -DCMAKE_CUDA_COMPILER="$nvcc" "-DCMAKE_CUDA_ARCHITECTURES=$cuda_architectures")
fi
echo "build-stage.sh: CUDA $with_cuda${nvcc:+ ($nvcc)}, $jobs jobs, tests $run_tests"

cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUNVEIL_BUILD_SERVER=ON \
  "-DUNVEIL_SHARED_DATA_DIR=$test_data_dir" "${cuda_args[@]}"
cmake --build "$build_dir" -j"$jobs"

if [ "$run_tests" = 1 ]; then
  # Several tests read the real data beside the checkout; without it they fail, so say where it goes.
  if [ ! -d "$test_data_dir" ]; then
    echo "build-stage.sh: the tests read data from $test_data_dir, which is missing: mount it there" \
      "(podman build -v DATA:$test_data_dir:ro) or build with --build-arg RUN_TESTS=0" >&2
    exit 1
  fi
  # gpu: no device during an image build; web: needs node, npm packages and a browser; deploy: checks these files.
  ctest --test-dir "$build_dir" --output-on-failure -j"$jobs" -LE 'gpu|web|deploy'
fi

mkdir -p "$prefix/bin" "$prefix/lib" "$prefix/share/unveil"
install -m 0755 "$build_dir/app/unveil" "$prefix/bin/unveil"
strip --strip-debug "$prefix/bin/unveil"
install -m 0755 docker/entrypoint.sh "$prefix/bin/unveil-entrypoint"
cp -r web "$prefix/share/unveil/web"
cp -r examples "$prefix/share/unveil/examples"
if ldd "$prefix/bin/unveil" | grep -q 'not found'; then
  ldd "$prefix/bin/unveil" >&2
  exit 1
fi
# Every library ldd resolves except the C runtime (the runtime base has the same one) and CUDA (the runtime base
# has the toolkit's libraries; the driver's libcuda comes from the host through the container toolkit).
ldd "$prefix/bin/unveil" | awk '/=> \// {print $3}' | while read -r lib; do
  case "$(basename "$lib")" in
    ld-linux* | libc.so* | libm.so* | libpthread.so* | libdl.so* | librt.so* | libstdc++.so* | libgcc_s.so*) continue ;;
    libcuda.so* | libnvidia*) continue ;;
  esac
  case "$lib" in /usr/local/cuda*) continue ;; esac
  cp -L "$lib" "$prefix/lib/"
done
echo "build-stage.sh: installed to $prefix:"
ls -l "$prefix/bin" "$prefix/lib"
