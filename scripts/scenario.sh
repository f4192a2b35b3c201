#!/usr/bin/env bash
# One scenario end to end: builds its volume (cached), writes its two views and renders them, plain and with the
# lens on the hidden feature. usage: scripts/scenario.sh baggage|streamlines|aircraft [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:?usage: scripts/scenario.sh baggage|streamlines|aircraft [OUT_DIR]}
out=${2:-out/scenarios}
build=${BUILD:-build}
if [ ! -x "$build/app/unveil" ]; then
  cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release
  cmake --build "$build" --target unveil
fi
unveil="$build/app/unveil"
mkdir -p "$out"
if [ "$name" = baggage ]; then
  # The bag is procedural: the examples' views are tuned to it (the lens opens on the shuriken's visible tip).
  "$unveil" scenario baggage --out "$out/cache" > "$out/baggage.json"
  "$unveil" render --volume demo --view examples/demo-default.json --out "$out/baggage.png"
  "$unveil" render --volume demo --view examples/demo-lens.json --out "$out/baggage-lens.png"
else
  "$unveil" scenario "$name" --out "$out/cache" --view "$out/$name-lens.json" > "$out/$name.json"
  volume=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["volume"])' "$out/$name.json")
  "$unveil" render --volume "$volume" --view "$out/$name-lens-plain.json" --out "$out/$name.png"
  "$unveil" render --volume "$volume" --view "$out/$name-lens.json" --out "$out/$name-lens.png"
fi
cat "$out/$name.json"
echo "scenario $name: images in $out/$name.png and $out/$name-lens.png"
