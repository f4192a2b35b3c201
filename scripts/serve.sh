#!/usr/bin/env bash
# Sets up and builds unveil (Debian 12 packages via apt), then serves the built-in demo bag at http://127.0.0.1:8080/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec "${UNVEIL_BUILD_DIR:-build}/app/unveil" serve "$@"
