#!/usr/bin/env bash
# Sourced by the GPU scripts (all_session.sh, call.sh): the load scripts call BUILD/app/unveil and
# BUILD/bench/loadgen/unveil_loadgen, so makeBuildTree sets $bin to a tree of wrappers of the bundle in $gpu.
makeBuildTree() {
  bin=$(mktemp -d)
  mkdir -p "$bin/app" "$bin/bench/loadgen"
  printf '#!/usr/bin/env bash\nexec bash %s/%s/run unveil "$@"\n' "$PWD" "$gpu" > "$bin/app/unveil"
  printf '#!/usr/bin/env bash\nexec bash %s/%s/run unveil_loadgen "$@"\n' "$PWD" "$gpu" > "$bin/bench/loadgen/unveil_loadgen"
  chmod +x "$bin/app/unveil" "$bin/bench/loadgen/unveil_loadgen"
  bash "$gpu/run" unveil --help > /dev/null 2>&1 || true  # unpacks the bundle once, before concurrent starts
}
