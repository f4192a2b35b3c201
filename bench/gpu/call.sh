#!/usr/bin/env bash
# The one GPU entry point: runs on the GPU machine from the repository root, over the bundle in .gpu/ (made here by
# bench/gpu/prepare_all.sh from a CUDA build), and measures the named PARTS in order, each only while the call has
# time left for it (CALL_SECONDS in all, default 570), with the fuzz targets of .gpu/fuzz.tar.xz on the spare
# cores meanwhile (bench/gpu/fuzz_beside.sh). Logs and JSON go to $OUT.
#   tests        every GPU test program (GPU_TESTS, GPU_TEST_FILTER as in all_session.sh)
#   lens-paths   64 sessions at 1280x720 orbiting with the lens open on the 512^3 demo bag, the automatic path in
#                the frame (--lens-path-workers 0) against on the path workers (the default), one server each
#                (bench/loadgen/run_lens_paths.sh; LENS_SESSIONS, LENS_SECONDS, VARIANTS), for each of LENS_TARGETS
#                in turn (default "battery shuriken": the load generator's default target, whose automatic standoff
#                costs the most, and the shuriken's tip behind the mugs, whose path goes through the gap)
#   lens-resolve the lens's automatic standoff and fov on the host's CPU, on the 512^3 demo bag where the load
#                generator opens the lens, without and with the volume's cache of regions (unveil_lens_bench resolve)
#   render       the renderer at 1080p, 720p and 8K, with and without the lens, shading and skipping on
#   launch       the render kernel's launch shapes (LAUNCH_SHAPES, `unveil_render_bench --cuda-launch`; BXxBY:MINBLOCKS
#                with :tile for 8x4-pixel warps) on the 512^3 demo bag at 1920x1080 and 1280x720, the lens off and on,
#                shading on, skipping on and off: each shape's kernel median, registers, spills, resident blocks per SM
#                and whether its image equals the default 16x8:6's byte for byte; and the share of the texture-fetch
#                ceiling without skipping at 1080p (fetches and samples per second over the ceiling, the lines'
#                fractionOfCeiling and samplesFractionOfCeiling; alone: unveil_render_bench --backend cuda --volume
#                demo:512 --sizes 1920x1080 --lens both --shading on --skipping off). Summary by
#                bench/gpu/launch_summary.py, JSON in $OUT/launch. About 60 to 120 s
#   order        the render kernel's blocks in row order against dearest first (`:longest`, render/tile_order.h),
#                and empty space skipped by bricks alone against by the CPU's clear-cell distances too (`:cells`,
#                CudaCellDistanceSampler), for ORDER_SHAPES (default 16x8:6 and 8x8:12 in those combinations) on the
#                512^3 demo bag at 1920x1080, 1280x720 and 7680x4320, the lens off and on, shading and skipping on, ORDER_ROUNDS times (default 2); each line
#                with how the card scheduled one frame's blocks (--cuda-block-times: span, longest block and when it
#                started, the tail while half the SMs stood idle). JSON in $OUT/order. About 80 s
#   bandwidth    one session's bytes per frame and Mbit/s at 1280x720 and 1920x1080, full and slow-link, interacting
#                and pausing, on the 512^3 demo bag (bench/loadgen/run_bandwidth.sh; BANDWIDTH_SECONDS a run, default
#                10: about 100 s)
#   packed       the still frame with encoding (JPEG quality 90, the session's still frame) of a bag packed from real
#                scans in 800 x 512 x 512 voxels (bench/gpu/prepare_all.sh packs it), its default view, at 1280x720 and
#                1920x1080, the lens off and on, shading on (`unveil_render_bench --jpeg on`'s endToEndMedianMs)
#   wsclient     a client on no project code (bench/loadgen/ws_lens_client.py, Python's websockets from .gpu/pylib)
#                as the 64th session at 1280x720 beside 63 of the load generator's lens-orbit sessions, the lens open
#                and the automatic path on, on the 512^3 demo bag (bench/loadgen/run_ws_client.sh)
#   hostile      a signed-in session beside 64 unauthenticated 500 MiB uploads, and a client's requests beside a
#                flood of wrong secrets (bench/loadgen/run_hostile.sh on the card)
#   screening, server, stalled, soak, ab   the parts of bench/gpu/all_session.sh of those names
# usage: PARTS="tests lens-paths render" bash bench/gpu/call.sh   (the launch shapes alone: PARTS=launch)
set -uo pipefail
call=${CALL_SECONDS:-570}
parts=${PARTS:-tests lens-paths render hostile}
gpu=${GPU_DIR:-.gpu}
out=${OUT:-/tmp/unveil-gpu-out}
mkdir -p "$out"
export LD_LIBRARY_PATH=/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
export UNVEIL_SHARED_DATA_DIR=$PWD/$gpu/data
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv,noheader | tee "$out/card.txt"
cat "$gpu/commit.txt" 2>/dev/null | tee "$out/commit.txt"  # written by prepare_all.sh

source "$(dirname "$0")/bundle_tree.sh"
makeBuildTree

# part NAME NEEDED_SECONDS LIMIT_SECONDS COMMAND...: runs COMMAND for at most LIMIT_SECONDS (cut to what the call
# has left), or says it is skipped when fewer than NEEDED_SECONDS are left.
part() {
  local name=$1 need=$2 limit=$3
  shift 3
  if [ $((SECONDS + need)) -gt "$call" ]; then
    echo "== $name skipped at $SECONDS s"
    return
  fi
  [ $((SECONDS + limit)) -gt "$call" ] && limit=$((call - SECONDS))
  echo "== $name at $SECONDS s"
  timeout "$limit" "$@" 2>&1 | grep -v "^$"
}

# The fuzz targets of .gpu/fuzz.tar.xz (bench/gpu/prepare_fuzz.sh) on the machine's cores 8 to 15 meanwhile.
[ -f "$gpu/fuzz.tar.xz" ] && bash bench/gpu/fuzz_beside.sh start $((call - 40))
for name in $parts; do
  case "$name" in
    tests)
      part tests 60 200 env PART=tests bash bench/gpu/all_session.sh ;;
    lens-paths)
      for target in ${LENS_TARGETS:-battery shuriken}; do
        mkdir -p "$out/lens-paths/$target"
        echo "lens target: $target"
        part lens-paths 120 300 env WIDTH=1280 HEIGHT=720 LOADGEN_THREADS=8 LENS_TARGET="$target" \
          bash bench/loadgen/run_lens_paths.sh "$bin" "$out/lens-paths/$target" "${LENS_SESSIONS:-64}" \
          "${LENS_SECONDS:-25}" --backend cuda --demo-size 512 --io-threads 4 --max-sessions-per-client 64
      done ;;
    lens-resolve)
      part lens-resolve 20 60 bash "$gpu/run" unveil_lens_bench resolve --size 512 --repeats 5 ;;
    render)
      part render 60 150 env PART=bench bash bench/gpu/all_session.sh ;;
    launch)
      mkdir -p "$out/launch"
      part launch 60 180 bash -c 'timeout 170 bash "$1/run" unveil_render_bench --backend cuda --volume demo:512 \
          --sizes 1920x1080,1280x720 --frames 30 --lens both --shading on --skipping both --jpeg off \
          --cuda-launch "$2" > "$3/launch/launch.jsonl" 2> "$3/launch/launch.err"; echo "unveil_render_bench rc $?"
        tail -3 "$3/launch/launch.err"
        python3 bench/gpu/launch_summary.py "$3/launch/launch.jsonl"' _ "$gpu" \
        "${LAUNCH_SHAPES:-16x8:6,16x8:6:tile,8x16:6,32x4:6,32x4:6:tile,8x8:8,8x8:12,8x8:16,16x8:4,16x8:8,16x16:3,16x16:4,32x8:3,32x8:3:tile}" \
        "$out" ;;
    order)
      mkdir -p "$out/order"
      part order 40 230 bash -c 'for round in $(seq "$4"); do
          timeout 100 bash "$1/run" unveil_render_bench --backend cuda --volume demo:512 \
            --sizes 1920x1080,1280x720,7680x4320 --frames 30 --lens both --shading on --skipping on --jpeg off \
            --cuda-launch "$2" --cuda-block-times on > "$3/order/order-$round.jsonl" 2> "$3/order/order-$round.err"
          echo "round $round: unveil_render_bench rc $?"
          tail -3 "$3/order/order-$round.err"
          python3 bench/gpu/launch_summary.py "$3/order/order-$round.jsonl"
        done' _ "$gpu" "${ORDER_SHAPES:-16x8:6,16x8:6:cells,16x8:6:longest,16x8:6:cells:longest,8x8:12:longest,8x8:12:cells:longest}" "$out" "${ORDER_ROUNDS:-2}" ;;
    bandwidth)
      part bandwidth 60 150 bash bench/loadgen/run_bandwidth.sh "$bin" "$out/bandwidth" "${BANDWIDTH_SECONDS:-10}" \
        18090 --backend cuda --demo-size 512 ;;
    packed)
      mkdir -p "$out/packed"
      part packed 40 150 bash -c 'timeout 140 bash "$1/run" unveil_render_bench --backend cuda \
          --volume "$1/data/packed/real-items-800.nrrd" --view examples/packs/real-items-default.json \
          --sizes 1280x720,1920x1080 --frames 20 --lens both --shading on --jpeg on --jpeg-quality 90 \
          > "$2/packed/packed.jsonl" 2> "$2/packed/packed.err"; echo "unveil_render_bench rc $?"
        tail -3 "$2/packed/packed.err"
        python3 -c "import json,sys
for l in open(sys.argv[1]):
    j = json.loads(l)
    if j.get(\"kind\") == \"frame\":
        print(j[\"width\"], j[\"height\"], \"lens\", j[\"lens\"], \"skipping\", j[\"skipping\"], \"render\", round(j[\"medianMs\"], 3), \"ms, with JPEG\",
              round(j[\"jpeg\"][\"endToEndMedianMs\"], 3), \"ms,\", j[\"jpeg\"][\"bytes\"], \"bytes\", j[\"jpeg\"][\"encoder\"])" \
          "$2/packed/packed.jsonl"' _ "$gpu" "$out" ;;
    wsclient)
      part wsclient 60 120 env PYTHONPATH="$PWD/$gpu/pylib" bash bench/loadgen/run_ws_client.sh "$bin" "$out/wsclient" \
        63 25 --backend cuda --io-threads 4 ;;
    hostile)
      mkdir -p "$out/hostile"
      part hostile 150 240 bash bench/loadgen/run_hostile.sh "$bin" "$out/hostile" cuda 30 64 512 ;;
    screening | server | stalled | soak | ab)
      part "$name" 60 300 env PART="$name" bash bench/gpu/all_session.sh ;;
    *)
      echo "== unknown part $name (parts: tests lens-paths lens-resolve render launch order bandwidth packed wsclient hostile screening server stalled soak ab)" ;;
  esac
done
# The fuzz runs end on their own 40 s before the call's end; collect waits for them.
[ -f "$gpu/fuzz.tar.xz" ] && FUZZ_WAIT=$((call - SECONDS > 30 ? call - SECONDS - 30 : 0)) bash bench/gpu/fuzz_beside.sh collect
echo "== call done at $SECONDS s"
