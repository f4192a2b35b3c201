#!/usr/bin/env bash
# Hostile clients against one `unveil serve` (BACKEND cpu or cuda), loopback only, SECONDS a phase:
#   bodies   --auth proxy trusting loopback: one signed-in session (the load generator's lens script, 640x480, 30
#            commands/s) alone, then beside CLIENTS unauthenticated clients announcing 500 MiB uploads and sending
#            them until answered, again and again (hostile_clients.py bodies). The server's VmRSS is sampled every
#            second from start (idle) to end.
#   secrets  --auth tokens: a signed-in client's requests (hostile_clients.py probe: a token verified before, small
#            renders, fresh tokens' first requests) alone, then beside 60 threads from 15 source addresses sending
#            wrong secrets for one token id.
# The hostile clients run at ATTACKER_NICE (default 0); 19 lets them take only the CPU the server leaves, as they
# would from machines of their own. Prints one JSON summary. SERVE_ARGS go to the server.
# usage: bench/loadgen/run_hostile.sh BUILD_DIR OUT_DIR [BACKEND] [SECONDS] [CLIENTS] [DEMO_SIZE] [PORT]
set -euo pipefail
source "$(dirname "$0")/serve_lib.sh"
here=$(cd "$(dirname "$0")" && pwd)
build=${1:?build dir}
out=${2:?output dir}
backend=${3:-cpu}
seconds=${4:-30}
clients=${5:-64}
demo=${6:-256}
port=${7:-18099}
mkdir -p "$out"

sampleRss() {  # sampleRss FILE: the server's VmRSS (KiB) every second until the server goes
  : > "$1"
  while kill -0 "$server" 2>/dev/null; do
    awk '/VmRSS/ {print $2}' "/proc/$server/status" >> "$1" 2>/dev/null || true
    sleep 1
  done
}

# ---- bodies ----
startServer "$build" "$out/serve-bodies.log" --backend "$backend" --port "$port" --demo-size "$demo" \
  --log-level warn --auth proxy --trusted-proxy 127.0.0.1 ${SERVE_ARGS:-}
sleep 2
sampleRss "$out/rss-bodies.tsv" &
sampler=$!
sleep 5  # idle
session() {  # session NAME: the signed-in session for SECONDS
  "$build/bench/loadgen/unveil_loadgen" --port "$port" --clients 1 --duration "$seconds" --rate 30 --width 640 \
    --height 480 --user-prefix screener --out "$out/$1.json" > "$out/$1.txt"
}
echo "alone $(date +%s)" > "$out/phases.txt"
session alone
echo "beside $(date +%s)" >> "$out/phases.txt"
nice -n "${ATTACKER_NICE:-0}" python3 "$here/hostile_clients.py" bodies --port "$port" --clients "$clients" --duration "$seconds" \
  > "$out/bodies.json" &
flood=$!
session beside
wait "$flood"
echo "end $(date +%s)" >> "$out/phases.txt"
stopServer
wait "$sampler" 2>/dev/null || true

# ---- secrets ----
tokens="$out/tokens.json"
rm -f "$tokens" "$out/fresh.txt"
probe=$("$build/app/unveil" token new --user probe --role screener --tokens-file "$tokens" 2> /dev/null)
target=$("$build/app/unveil" token new --user target --role screener --tokens-file "$tokens" 2> /dev/null)
for i in $(seq 1 $((2 * seconds + 10))); do
  "$build/app/unveil" token new --user "fresh$i" --role screener --tokens-file "$tokens" >> "$out/fresh.txt" 2> /dev/null
done
targetId=${target#unveil_}
targetId=${targetId%%.*}
startServer "$build" "$out/serve-secrets.log" --backend "$backend" --port "$port" --demo-size "$demo" \
  --log-level warn --auth tokens --tokens-file "$tokens" ${SERVE_ARGS:-}
sleep 2
python3 -c 'import http.client, sys
c = http.client.HTTPConnection("127.0.0.1", int(sys.argv[1]), timeout=30)
c.request("GET", "/api/v1/volumes", headers={"Authorization": "Bearer " + sys.argv[2]})
c.getresponse().read()' "$port" "$probe"
head -n "$seconds" "$out/fresh.txt" > "$out/fresh-alone.txt"
tail -n +"$((seconds + 1))" "$out/fresh.txt" > "$out/fresh-beside.txt"
python3 "$here/hostile_clients.py" probe --port "$port" --token "$probe" --fresh-tokens "$out/fresh-alone.txt" \
  --duration "$seconds" > "$out/probe-alone.json"
nice -n "${ATTACKER_NICE:-0}" python3 "$here/hostile_clients.py" secrets --port "$port" --token-id "$targetId" --duration "$seconds" \
  > "$out/secrets.json" &
flood=$!
python3 "$here/hostile_clients.py" probe --port "$port" --token "$probe" --fresh-tokens "$out/fresh-beside.txt" \
  --duration "$seconds" > "$out/probe-beside.json"
wait "$flood"
stopServer

python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
phases = {}
for line in open(os.path.join(out, "phases.txt")):
    name, at = line.split()
    phases[name] = int(at)
rss = [int(x) for x in open(os.path.join(out, "rss-bodies.tsv")) if x.strip()]
# One sample a second from two seconds after the server started: the first five are idle.
idle = rss[:5]
# The session alone: from its start to the flood's (a sample a second, the first counted from the server's start).
alone_rss = rss[5:5 + (phases["beside"] - phases["alone"])] or idle
beside_rss = rss[5 + (phases["beside"] - phases["alone"]):] or rss
load = lambda name: json.load(open(os.path.join(out, name)))
alone, beside = load("alone.json"), load("beside.json")
fps = lambda j: j["total"]["framesPerSecondPerClient"]
print(json.dumps({
    "bodies": {
        "rssIdleKiB": max(idle), "rssSessionAloneMaxKiB": max(alone_rss), "rssBesideMaxKiB": max(beside_rss),
        "floodRssOverSessionAloneMiB": round((max(beside_rss) - max(alone_rss)) / 1024, 1),
        "rssMaxOverIdleMiB": round((max(rss) - max(idle)) / 1024, 1),
        "sessionFramesPerSecond": {"alone": fps(alone), "beside": fps(beside)},
        "sessionFrameRateRatio": round(fps(beside) / fps(alone), 3) if fps(alone) else None,
        "sessionP99Ms": {"alone": alone["latencyMs"]["p99"], "beside": beside["latencyMs"]["p99"]},
        "flood": load("bodies.json"),
    },
    "secrets": {"alone": load("probe-alone.json"), "beside": load("probe-beside.json"), "flood": load("secrets.json")},
}, indent=1))
PY
