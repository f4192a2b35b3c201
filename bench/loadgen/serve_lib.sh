# Sourced by the load scripts: `unveil serve` in the background for the length of the script.
# startServer BUILD_DIR LOG SERVE_OPTIONS...: starts it logging to LOG and waits for it to serve, up to
# SERVE_START_SECONDS (environment, default 120: a big demo bag is made at start, slowly on a busy machine); the
# script ends, naming LOG, if the server exits or does not serve by then. Sets $server.
# stopServer: stops it and waits for it to go; harmless when it is stopped already.
# However the script ends (done, a failed command under set -e, Ctrl-C, TERM or HUP), the server is stopped and then
# the script's own atExit function runs, where it has one: what the script leaves behind is removed there. Sourcing
# this file sets the traps, so a script defines atExit before it makes anything that must go.
server=

stopServer() {
  if [ -n "$server" ]; then
    # The server may have gone already (stopped before, or crashed): nothing to stop is not a failure.
    kill -TERM "$server" 2> /dev/null || true
    wait "$server" 2> /dev/null || true
    server=
  fi
}

serveLibExit() {
  # A child forked for `cmd &` holds these traps until it execs: a signal in that moment is not the script's end.
  [ "$BASHPID" = "$$" ] || return 0
  stopServer
  if declare -F atExit > /dev/null; then atExit || true; fi
}
trap serveLibExit EXIT
# A signal ends the script through exit, so that the EXIT trap runs (bash runs it for exit, not for every signal).
trap 'exit 129' HUP
trap 'exit 130' INT
trap 'exit 143' TERM

startServer() {
  local build=$1 log=$2
  shift 2
  "$build/app/unveil" serve "$@" > "$log" 2>&1 &
  server=$!
  for _ in $(seq 1 $((${SERVE_START_SECONDS:-120} * 10))); do
    grep -q "serving" "$log" && return 0
    kill -0 "$server" 2> /dev/null || break
    sleep 0.1
  done
  echo "unveil serve did not start; its log: $log" >&2
  tail -n 5 "$log" >&2 || true
  exit 1
}
