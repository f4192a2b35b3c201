#!/usr/bin/env bash
# Sets up, builds and runs every test through ctest (GPU tests skip themselves without a GPU).
set -euo pipefail
cd "$(dirname "$0")/.."
# The web client's browser tests need node (Debian's when there is none) before CMake looks for it.
if ! command -v node >/dev/null 2>&1; then
  sudo=""
  [ "$(id -u)" = "0" ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nodejs npm
fi
scripts/setup.sh
# playwright-core drives the system's chromium (scripts/packages.txt); it never downloads a browser.
(cd tests/web && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)
build_dir=${UNVEIL_BUILD_DIR:-build}
ctest --test-dir "$build_dir" --output-on-failure -j"$(nproc)" "$@"
