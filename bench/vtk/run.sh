#!/usr/bin/env bash
# Side-by-side CPU benchmark: unveil's CPU backend against VTK's fixed-point CPU ray caster, same volume and view.
#
#   bench/vtk/run.sh [BUILD_DIR]          (default build-bench; needs unveil_render_bench, unveil, unveil_export_raw)
#
# Environment: FRAMES (timed frames per variant, default 5), ROUNDS (unveil and VTK alternate this many times,
# default 3), OUT (results folder, default /tmp/unveil-vtk-compare), LENS (1: also time unveil with the lens).
# Besides wall-clock medians it records CPU time per frame (all threads), which sharing the machine with other
# work disturbs much less: VTK's from inside its process, unveil's by unveil_cpu_time.py.
# Needs Debian's python3-vtk9 and xvfb (VTK draws its CPU-rendered image through an OpenGL window).
set -euo pipefail

cd "$(dirname "$0")/../.."
BUILD=${1:-build-bench}
FRAMES=${FRAMES:-5}
ROUNDS=${ROUNDS:-3}
OUT=${OUT:-/tmp/unveil-vtk-compare}
LENS=${LENS:-1}
PY=/usr/bin/python3
HERE=bench/vtk
mkdir -p "$OUT"

for tool in "$BUILD/bench/render/unveil_render_bench" "$BUILD/app/unveil" "$BUILD/bench/vtk/unveil_export_raw"; do
  [[ -x $tool ]] || { echo "missing $tool: build it first (see bench/RESULTS.md)" >&2; exit 1; }
done
command -v xvfb-run >/dev/null || { echo "xvfb-run missing: apt-get install -y xvfb" >&2; exit 1; }
$PY -c 'import vtk' 2>/dev/null || { echo "VTK missing: apt-get install -y python3-vtk9" >&2; exit 1; }

vtk_run() { xvfb-run -a -s "-screen 0 1920x1080x24" $PY $HERE/vtk_compare.py --volume "$OUT/bag" "$@"; }

echo "== volume and images ($OUT)"
"$BUILD/bench/vtk/unveil_export_raw" "$OUT/bag" 256 >/dev/null
for shading in on off; do
  name=$([[ $shading == on ]] && echo shaded || echo unshaded)
  $PY $HERE/vtk_compare.py --write-view "$OUT/view-$name.json" --view-shading $shading
  "$BUILD/app/unveil" render --backend cpu --volume demo --view "$OUT/view-$name.json" --out "$OUT/unveil-$name.png"
done
vtk_run --frames 1 --png "$OUT/vtk-SHADING.png" >/dev/null

: >"$OUT/unveil.jsonl"
: >"$OUT/vtk.jsonl"
: >"$OUT/unveil-lens.jsonl"
: >"$OUT/unveil-cpu.jsonl"
for round in $(seq "$ROUNDS"); do
  echo "== round $round/$ROUNDS (load: $(cut -d' ' -f1-3 /proc/loadavg))"
  "$BUILD/bench/render/unveil_render_bench" --backend cpu --volume demo:256 --sizes 1280x720 --frames "$FRAMES" \
    --lens off | tee -a "$OUT/unveil.jsonl"
  vtk_run --frames "$FRAMES" | tee -a "$OUT/vtk.jsonl"
  if [[ $LENS == 1 ]]; then
    "$BUILD/bench/render/unveil_render_bench" --backend cpu --volume demo:256 --sizes 1280x720 --frames "$FRAMES" \
      --lens on | tee -a "$OUT/unveil-lens.jsonl"
  fi
done
echo "== CPU time per frame (load: $(cut -d' ' -f1-3 /proc/loadavg))"
$PY $HERE/unveil_cpu_time.py "$BUILD/bench/render/unveil_render_bench" "$FRAMES" | tee -a "$OUT/unveil-cpu.jsonl"

echo
echo "== $(date), commit $(git rev-parse --short HEAD), $(nproc) cores, $(lscpu | grep 'Model name' | sed 's/ \+/ /g')"
$PY $HERE/summarize.py --unveil "$OUT/unveil.jsonl" --unveil "$OUT/unveil-lens.jsonl" --vtk "$OUT/vtk.jsonl" \
  --cpu "$OUT/unveil-cpu.jsonl" | tee "$OUT/table.md"
