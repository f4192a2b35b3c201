#!/usr/bin/env bash
# unveil's CPU backend against VTK's fixed-point CPU ray caster on real scans: every scene x transfer function, shaded.
#
#   bench/vtk/run_real.sh [BUILD_DIR ...]     (default build; each needs bench/render/unveil_render_bench and
#                                               app/unveil, the first also bench/vtk/unveil_export_raw)
#
# Several build folders (e.g. the renderer before and after a change) are timed in the same rounds, named by their
# folder. Environment: SCENES (default: every scene of real_views.py: demo engine chest head pack), TFS (default
# "opaque translucent"), FRAMES (timed frames per variant, default 3), ROUNDS (rounds, default 2; in each round
# every renderer renders every scene, unveil's and VTK's runs alternating), OUT (default /tmp/unveil-vtk-real),
# DATA (the scans, default ../shared/data beside the repository), SHADING (on, the default, or off).
# Each renderer reports wall-clock time and CPU time (all threads) per frame from inside its process; the images
# (unveil render --view, VTK's warm-up frame) are compared per scene. summarize.py --real OUT prints the table.
# Needs Debian's python3-vtk9, python3-numpy and xvfb.
set -euo pipefail

cd "$(dirname "$0")/../.."
BUILDS=("$@")
[[ ${#BUILDS[@]} -gt 0 ]] || BUILDS=(build)
TFS=${TFS:-opaque translucent}
FRAMES=${FRAMES:-3}
ROUNDS=${ROUNDS:-2}
OUT=${OUT:-/tmp/unveil-vtk-real}
SHADING=${SHADING:-on}
DATA=${DATA:-$(cd .. && pwd)/shared/data}
PY=/usr/bin/python3
HERE=bench/vtk
SCENES=${SCENES:-$($PY $HERE/real_views.py list | cut -d' ' -f1 | tr '\n' ' ')}
mkdir -p "$OUT"

for b in "${BUILDS[@]}"; do
  for tool in "$b/bench/render/unveil_render_bench" "$b/app/unveil"; do
    [[ -x $tool ]] || { echo "missing $tool: build it first (see bench/RESULTS.md)" >&2; exit 1; }
  done
done
EXPORT=${BUILDS[0]}/bench/vtk/unveil_export_raw
[[ -x $EXPORT ]] || { echo "missing $EXPORT" >&2; exit 1; }
command -v xvfb-run >/dev/null || { echo "xvfb-run missing: apt-get install -y xvfb" >&2; exit 1; }
$PY -c 'import vtk, numpy' 2>/dev/null || { echo "apt-get install -y python3-vtk9 python3-numpy" >&2; exit 1; }

vtk_run() { xvfb-run -a -s "-screen 0 1920x1080x24" $PY $HERE/vtk_compare.py --shading "$SHADING" "$@"; }
name_of() { basename "$(cd "$1" && pwd)"; }

echo "== volumes, views and images ($OUT)"
: >"$OUT/images.jsonl"
for scene in $SCENES; do
  source=$($PY $HERE/real_views.py list | awk -v s="$scene" '$1 == s { print $2 }')
  case $source in
    demo:*) ;;
    PACK) "${BUILDS[0]}/app/unveil" pack examples/packs/real-items-bag.json --out "$OUT/pack.nrrd" --data-root "$DATA" \
            --encoding raw --quiet
          source=$OUT/pack.nrrd ;;
    *) source=$DATA/$source ;;
  esac
  echo "$source" >"$OUT/$scene.source"
  "$EXPORT" "$OUT/$scene" "$source" >/dev/null
  for tf in $TFS; do
    $PY $HERE/real_views.py write "$scene" "$tf" "$OUT/$scene.json" "$OUT/$scene-$tf.view.json" \
      $([[ $SHADING == off ]] && echo --unshaded)
    vtk_run --volume "$OUT/$scene" --view "$OUT/$scene-$tf.view.json" --frames 1 --png "$OUT/vtk-$scene-$tf.png" \
      >/dev/null
    for b in "${BUILDS[@]}"; do
      n=$(name_of "$b")
      "$b/app/unveil" render --backend cpu --volume "$source" --view "$OUT/$scene-$tf.view.json" \
        --out "$OUT/$n-$scene-$tf.png"
      $PY $HERE/vtk_compare.py --compare "$OUT/$n-$scene-$tf.png" "$OUT/vtk-$scene-$tf.png" |
        sed "s/^{/{\"scene\": \"$scene\", \"tf\": \"$tf\", \"renderer\": \"$n\", \"against\": \"vtk\", /" >>"$OUT/images.jsonl"
      if [[ $b != "${BUILDS[0]}" ]]; then
        n0=$(name_of "${BUILDS[0]}")
        $PY $HERE/vtk_compare.py --compare "$OUT/$n-$scene-$tf.png" "$OUT/$n0-$scene-$tf.png" |
          sed "s/^{/{\"scene\": \"$scene\", \"tf\": \"$tf\", \"renderer\": \"$n\", \"against\": \"$n0\", /" >>"$OUT/images.jsonl"
      fi
    done
  done
done

: >"$OUT/frames.jsonl"
for round in $(seq "$ROUNDS"); do
  for scene in $SCENES; do
    source=$(cat "$OUT/$scene.source")
    for tf in $TFS; do
      echo "== round $round/$ROUNDS $scene $tf (load: $(cut -d' ' -f1-3 /proc/loadavg))"
      for b in "${BUILDS[@]}"; do
        "$b/bench/render/unveil_render_bench" --backend cpu --volume "$source" --view "$OUT/$scene-$tf.view.json" \
          --sizes 1280x720 --frames "$FRAMES" --lens off --shading "$SHADING" --skipping on | grep '"kind":"frame"' |
          sed "s/^{/{\"scene\":\"$scene\",\"tf\":\"$tf\",\"renderer\":\"$(name_of "$b")\",\"round\":$round,\"load\":\"$(cut -d' ' -f1 /proc/loadavg)\",/" |
          tee -a "$OUT/frames.jsonl"
      done
      vtk_run --volume "$OUT/$scene" --view "$OUT/$scene-$tf.view.json" --frames "$FRAMES" |
        sed "s/\"renderer\": \"vtkFixed/\"mapper\": \"vtkFixed/; s/^{/{\"scene\": \"$scene\", \"tf\": \"$tf\", \"renderer\": \"vtk\", \"round\": $round, \"load\": \"$(cut -d' ' -f1 /proc/loadavg)\", /" |
        tee -a "$OUT/frames.jsonl"
    done
  done
done

echo
echo "== $(date), commit $(git rev-parse --short HEAD), $(nproc) cores, $(lscpu | grep 'Model name' | sed 's/ \+/ /g'), load $(cut -d' ' -f1-3 /proc/loadavg)"
$PY $HERE/summarize.py --real "$OUT" | tee "$OUT/table.md"
