# Sourced by the load scripts: `unveil serve` in the background for the length of the script.
# startServer BUILD_DIR LOG SERVE_OPTIONS...: starts it logging to LOG, stops it when the script exits (then runs
# the script's own atExit function, where it has one), and waits up to 30 s for it to serve. Sets $server.
startServer() {
  local build=$1 log=$2
  shift 2
  "$build/app/unveil" serve "$@" > "$log" 2>&1 &
  server=$!
  trap stopServer EXIT
  for _ in $(seq 1 300); do
    grep -q "serving" "$log" && break
    sleep 0.1
  done
}

stopServer() {
  kill -TERM "$server" 2>/dev/null
  wait "$server" 2>/dev/null || true
  if declare -F atExit > /dev/null; then atExit; fi
}
