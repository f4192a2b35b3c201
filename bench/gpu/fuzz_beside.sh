#!/usr/bin/env bash
# Runs the loader fuzz targets on the GPU machine's spare cores during a call's GPU work, one target per core
# (taskset, nice), so that the campaign's CPU-hours grow where sixteen cores are lent. The targets come from
# .gpu/fuzz.tar.xz (bench/gpu/prepare_fuzz.sh), their libraries from the GPU bundle, their seeds from fuzz/corpus/.
# Each run becomes a line of $OUT/fuzz/campaign-device.tsv (the columns of fuzz/campaign.sh's ledger); a crash
# leaves its input in $OUT/fuzz/artifacts/.
#   bash bench/gpu/fuzz_beside.sh start SECONDS    (returns at once; FUZZ_CORES, default "8-15" of the machine;
#                                                   FUZZ_CORES_PER_TARGET or FUZZ_PLAN, below)
#   bash bench/gpu/fuzz_beside.sh collect          (waits for the runs, at most FUZZ_WAIT seconds (default 60),
#                                                   then stops them)
set -uo pipefail
gpu=${GPU_DIR:-.gpu}
out=${OUT:-/tmp/unveil-gpu-out}/fuzz
work=/tmp/unveil-fuzz-beside
mkdir -p "$out/artifacts"

start() {
  local seconds=$1
  [ -f "$gpu/fuzz.tar.xz" ] || { echo "fuzz beside: no $gpu/fuzz.tar.xz"; return; }
  bash "$gpu/run" unveil --help > /dev/null 2>&1  # unpacks the GPU bundle, whose lib/ the targets use
  local libs
  libs="$(dirname "$(mktemp -u)")/gpu-bundle/lib"
  # Corpora stay from an earlier call on the same machine; its logs and ledger lines came back with it and go.
  rm -rf "${work:?}/bin" "$work/fuzz.tar" "$work"/*.tsv "$work"/*.log "$work"/*.status "$work"/*.times
  mkdir -p "$work/bin"
  if command -v xz > /dev/null; then
    xz -dc "$gpu/fuzz.tar.xz" > "$work/fuzz.tar"
  else
    python3 -c 'import lzma, sys; sys.stdout.buffer.write(lzma.open(sys.argv[1]).read())' "$gpu/fuzz.tar.xz" > "$work/fuzz.tar"
  fi
  tar -C "$work/bin" -xf "$work/fuzz.tar"
  # The targets in the archive's order (prepare_fuzz.sh's list, most in need first).
  local targets
  targets=$(tar -tf "$work/fuzz.tar" | grep '^fuzz_' | sed 's/^fuzz_//')
  # Libraries packed beside the targets come first (prepare_fuzz.sh), then the GPU bundle's.
  libs="$work/bin/lib:$libs"
  local cores=() first last
  IFS=- read -r first last <<< "${FUZZ_CORES:-8-15}"
  for ((c = first; c <= last; ++c)); do cores+=("$c"); done
  local i=0 commit
  commit=$(cat "$gpu/fuzz.commit" 2>/dev/null || echo unknown)
  # FUZZ_CORES_PER_TARGET processes per target (default 1), or FUZZ_PLAN ("dicos_tdr:5 inbox_names:3 ..."), each
  # on a core of its own, the processes of a target sharing its corpus.
  local per=${FUZZ_CORES_PER_TARGET:-1} runs=() entry
  if [ -n "${FUZZ_PLAN:-}" ]; then
    for entry in $FUZZ_PLAN; do
      for ((k = 0; k < ${entry#*:}; ++k)); do runs+=("${entry%%:*}"); done
    done
  else
    for t in $targets; do
      for ((k = 0; k < per; ++k)); do runs+=("$t"); done
    done
  fi
  local n=0
  for t in "${runs[@]}"; do
    [ "$i" -lt "${#cores[@]}" ] || break
    local core=${cores[$i]}
    i=$((i + 1))
    n=$((n + 1))
    local job="$t.$n"
    mkdir -p "$work/corpus/$t"
    local flags=(-max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1
                 -artifact_prefix="$out/artifacts/$t-")
    [ -f "fuzz/dict/$t.dict" ] && flags+=(-dict="fuzz/dict/$t.dict")
    # The subshell's `times` gives the fuzzer's own CPU time (user and system, second line).
    setsid bash -c '
      t=$1 core=$2 libs=$3 work=$4 out=$5 commit=$6 job=$7; shift 7
      began=$(date +%s)
      ( LD_LIBRARY_PATH="$libs" taskset -c "$core" nice -n 10 "$work/bin/fuzz_$t" "$@" "$work/corpus/$t" "fuzz/corpus/$t" \
          > "$work/$job.log" 2>&1; echo $? > "$work/$job.status"; times > "$work/$job.times" )
      wall=$(( $(date +%s) - began ))
      cpu=$(awk "NR == 2 { split(\$1, u, \"m\"); split(\$2, s, \"m\"); printf \"%d\", u[1] * 60 + u[2] + s[1] * 60 + s[2] }" "$work/$job.times")
      runs=$(grep -o "stat::number_of_executed_units: *[0-9]*" "$work/$job.log" | grep -o "[0-9]*$" || echo 0)
      files=$(find "$work/corpus/$t" -type f | wc -l)
      outcome=ok
      # Stopped by collect (libFuzzer exits 72 on SIGINT) is a run that found nothing.
      [ "$(cat "$work/$job.status")" = 0 ] || grep -q "libFuzzer: run interrupted" "$work/$job.log" || outcome="failed: $(grep -m1 -o "ERROR: [A-Za-z]*: [a-z -]*" "$work/$job.log" || echo exit)"
      printf "%s\t%s\t%s\t%d\t%d\t%d\t%d\t%s\n" "$(date -u +%Y-%m-%dT%H:%M:%SZ)" "$commit" "$t" "$wall" "$cpu" "${runs:-0}" \
        "$files" "$outcome" > "$work/$job.tsv"
      [ "$outcome" = ok ] || tail -n 80 "$work/$job.log" > "$out/$job-failure.log"
    ' fuzz-beside "$t" "$core" "$libs" "$work" "$out" "$commit" "$job" "${flags[@]}" < /dev/null > /dev/null 2>&1 &
  done
  echo "fuzz beside: $n runs of $(printf '%s\n' $targets | wc -l) targets for $seconds s on cores ${FUZZ_CORES:-8-15}"
}

collect() {
  local waited=0
  while pgrep -f "$work/bin/fuzz_" > /dev/null && [ "$waited" -lt "${FUZZ_WAIT:-60}" ]; do
    sleep 2
    waited=$((waited + 2))
  done
  # Past the wait, libFuzzer stops on SIGINT after printing its final statistics.
  pkill -INT -f "$work/bin/fuzz_" 2> /dev/null && sleep 3
  cat "$work"/*.tsv 2>/dev/null | tee -a "$out/campaign-device.tsv"
}

case "${1:-}" in
  start) start "${2:?seconds}" ;;
  collect) collect ;;
  *) sed -n '2,8p' "$0"; exit 2 ;;
esac
