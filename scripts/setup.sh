#!/usr/bin/env bash
# Installs the Debian 12 packages unveil builds against (when any is missing), then configures and builds.
set -euo pipefail
cd "$(dirname "$0")/.."
packages=$(grep -v '^#' scripts/packages.txt | tr '\n' ' ')
if ! dpkg -s $packages >/dev/null 2>&1; then
  sudo=""
  [ "$(id -u)" = "0" ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $packages
fi
build_dir=${UNVEIL_BUILD_DIR:-build}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="${UNVEIL_BUILD_TYPE:-RelWithDebInfo}" ${UNVEIL_CMAKE_ARGS:-}
cmake --build "$build_dir" -j"$(nproc)"
