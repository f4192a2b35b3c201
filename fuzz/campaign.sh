#!/usr/bin/env bash
# Long fuzz campaigns, one target at a time, round after round of SLICE-second runs (scripts/fuzz.sh, keeping each
# target's corpus in build-fuzz/corpus/), until every target has its share: 10^7 executions for each protocol target, a
# CPU-hour for each volume loader, and for each trajectory reader (a file reader like the loaders) a CPU-hour or
# 10^7 executions, whichever comes first. Each run is a line of build-fuzz/campaign.tsv (date, commit,
# target, wall and CPU seconds, executions, corpus files, outcome); the totals come from that ledger, so the
# campaign can stop at any time and go on later from where it was. Runs made on another machine (the GPU machine's
# spare cores, bench/gpu/fuzz_beside.sh) are kept in ledgers of their own beside it, build-fuzz/campaign-NAME.tsv,
# and count towards the totals.
# Usage: nice -n 19 fuzz/campaign.sh [SLICE_SECONDS]     (default 900; run it in the background; two on
#        different target lists can share the ledger)
#   UNVEIL_CAMPAIGN_TARGETS="a b ..."   only these targets (default: every one)
set -uo pipefail
cd "$(dirname "$0")/.."
slice=${1:-900}
ledger=build-fuzz/campaign.tsv
loaders="nrrd_attached nrrd_detached metaimage vti nifti raw_sidecar openvdb dicom"
# The new surface of the second hardening round counts as protocol targets: 10^7 executions each (the report
# reader among them, though it reads files).
protocol="view_json session_command rest_messages json_guard frame_header http_request screening_messages credentials
          inbox_names dicos_tdr"
tracks="tracks_csv tracks_json tracks_gzip vtk_polydata"
cpu_goal_s=3600
exec_goal=10000000
mkdir -p build-fuzz
[ -f "$ledger" ] || printf 'date\tcommit\ttarget\twall_s\tcpu_s\texecutions\tcorpus_files\toutcome\n' > "$ledger"

total() {  # total of column $2 for target $1, over this ledger and those of other machines (campaign-*.tsv)
  local ledgers=("$ledger") other
  for other in build-fuzz/campaign-*.tsv; do [ -f "$other" ] && ledgers+=("$other"); done
  awk -F'\t' -v t="$1" -v c="$2" '$3 == t { s += $c } END { printf "%d", s }' "${ledgers[@]}"
}
done_with() {
  case " $loaders " in *" $1 "*) [ "$(total "$1" 5)" -ge "$cpu_goal_s" ]; return ;; esac
  case " $tracks " in *" $1 "*) [ "$(total "$1" 5)" -ge "$cpu_goal_s" ] && return 0 ;; esac
  [ "$(total "$1" 6)" -ge "$exec_goal" ]
}

while :; do
  ran=0
  # Protocol targets and track readers first: they reach their goals sooner than the loaders.
  for t in ${UNVEIL_CAMPAIGN_TARGETS:-$protocol $tracks $loaders}; do
    done_with "$t" && continue
    ran=1
    log=build-fuzz/campaign-$t.log
    start=$SECONDS
    # CPU time of the fuzzer alone (user + system), as /usr/bin/time measures the process it runs.
    /usr/bin/time -f "%U %S" -o "build-fuzz/campaign-$t.time" scripts/fuzz.sh "$t" "$slice" > "$log" 2>&1
    status=$?
    wall=$((SECONDS - start))
    cpu=$(awk '{ printf "%d", $1 + $2 }' "build-fuzz/campaign-$t.time")
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "build-fuzz/logs/$t.log" | awk '{ s += $2 } END { printf "%d", s }')
    files=$(find "build-fuzz/corpus/$t" -type f | wc -l)
    outcome=ok
    [ "$status" = 0 ] || outcome="failed: $(grep -m1 -o 'ERROR: [A-Za-z]*: [a-z -]*' "$log" || echo "exit $status")"
    printf '%s\t%s\t%s\t%d\t%d\t%d\t%d\t%s\n' "$(date -u +%Y-%m-%dT%H:%M:%SZ)" "$(git rev-parse --short HEAD)" \
      "$t" "$wall" "$cpu" "$runs" "$files" "$outcome" >> "$ledger"
    if [ "$status" != 0 ]; then
      cp "$log" "build-fuzz/campaign-$t-failure-$(date +%s).log"
    fi
  done
  [ "$ran" = 1 ] || break
done
echo "every target has its share; totals:"
for t in $protocol $tracks $loaders; do
  printf '%-16s cpu %6d s  executions %10d\n' "$t" "$(total "$t" 5)" "$(total "$t" 6)"
done
