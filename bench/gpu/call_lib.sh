#!/usr/bin/env bash
# Sourced by the device-call scripts (one_call.sh, hardening_call.sh), which set `call`, the call's seconds:
# run NEEDED_SECONDS LIMIT_SECONDS PART [VAR=VALUE...] runs one PART of bench/gpu/all_session.sh for at most
# LIMIT_SECONDS, cut to the time left of the call, and skips it when fewer than NEEDED_SECONDS are left.
run() {
  local need=$1 limit=$2 part=$3
  shift 3
  if [ $((SECONDS + need)) -gt "${call:?set by the calling script}" ]; then echo "== $part skipped at $SECONDS s"; return; fi
  [ $((SECONDS + limit)) -gt "$call" ] && limit=$((call - SECONDS))
  env PART="$part" "$@" timeout "$limit" bash bench/gpu/all_session.sh 2>&1 | grep -v "^$"
}
