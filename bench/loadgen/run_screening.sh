#!/usr/bin/env bash
# Screening under load: SCREENERS sessions take BAGS bags from one queue (an inbox of SIZE^3 scans, SIZE default 128),
# each looks at its bag for BAG_SECONDS while orbiting and clears it, against `unveil serve` (BACKEND cpu or cuda, SQLite store
# in a fresh state folder, screeners told apart by a proxy header). Prints the load generator's figures (bags a
# minute, bag.next and bag.decide latency, frame rate while screening) and checks the store afterwards: every bag
# decided once, the audit chain whole. DURATION caps the run (seconds, default 600); SERVE_ARGS go to the server.
# usage: bench/loadgen/run_screening.sh BUILD_DIR OUT_DIR [BACKEND] [SCREENERS] [BAGS] [BAG_SECONDS] [PORT]
set -euo pipefail
source "$(dirname "$0")/serve_lib.sh"
build=${1:?build dir}
out=${2:?output dir}
backend=${3:-cpu}
screeners=${4:-16}
bags=${5:-64}
bag_seconds=${6:-3}
port=${7:-18096}
mkdir -p "$out"
work=$(mktemp -d)
mkdir -p "$work/inbox" "$work/state"
python3 - "$work/inbox" "$bags" "${SIZE:-128}" <<'PY'
import os, random, sys
inbox, count, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
for i in range(count):
    rnd = random.Random(i)
    data = bytearray(n * n * n)
    f = max(1, n // 128)
    for _ in range(12):  # boxes of random density: something to orbit around
        x0, y0, z0 = (rnd.randrange(8, n - 40 * f) for _ in range(3))
        sx, sy, sz = (rnd.randrange(8 * f, 32 * f) for _ in range(3))
        value = rnd.randrange(60, 250)
        for z in range(z0, z0 + sz):
            for y in range(y0, y0 + sy):
                row = (z * n + y) * n
                data[row + x0:row + x0 + sx] = bytes([value]) * sx
    header = f"NRRD0004\ntype: uint8\ndimension: 3\nsizes: {n} {n} {n}\nspacings: 3 3 3\nencoding: raw\n\n"
    tmp = os.path.join(inbox, f".bag-{i:04d}.nrrd")
    with open(tmp, "wb") as f:
        f.write(header.encode() + bytes(data))
    os.rename(tmp, os.path.join(inbox, f"bag-{i:04d}.nrrd"))
PY
atExit() { rm -rf "$work"; }
startServer "$build" "$out/serve.log" --backend "$backend" --port "$port" --demo-size 0 --log-level warn \
  --state-dir "$work/state" --inbox "$work/inbox" --max-sessions-per-client "$screeners" \
  --auth proxy --trusted-proxy 127.0.0.1 --max-resident-bags "$((screeners + 4))" ${SERVE_ARGS:-}
# The inbox is taken once its files stop growing: wait until every bag is queued.
for _ in $(seq 1 600); do
  queued=$(curl -s -H "X-Forwarded-User: bench" "http://127.0.0.1:$port/api/v1/bags" | python3 -c 'import json,sys; print(json.load(sys.stdin)["queues"]["level1"]["queued"])' 2>/dev/null || echo 0)
  [ "$queued" -ge "$bags" ] && break
  sleep 0.2
done
echo "queued: $queued bags"
"$build/bench/loadgen/unveil_loadgen" --mode screening --port "$port" --clients "$screeners" --duration "${DURATION:-600}" \
  --bag-seconds "$bag_seconds" --rate 20 --width 640 --height 480 --user-prefix screener --out "$out/screening.json"
curl -s -H "X-Forwarded-User: bench" "http://127.0.0.1:$port/api/v1/bags" > "$out/queues.json"
kill -TERM $server
wait $server 2>/dev/null || true
"$build/app/unveil" audit verify --state-dir "$work/state" > "$out/audit.txt" 2>&1 && echo "audit chain: ok" || echo "audit chain: FAILED"
python3 - "$out" "$bags" <<'PY'
import json, os, sys
out, bags = sys.argv[1], int(sys.argv[2])
queues = json.load(open(os.path.join(out, "queues.json")))["queues"]
load = json.load(open(os.path.join(out, "screening.json")))
print(json.dumps({"decidedClear": queues["decidedClear"], "allDecidedOnce": queues["decidedClear"] == bags and
                  load["screening"]["decisions"] == bags, "errors": load["total"]["errors"],
                  "errorCodes": load["total"]["errorCodes"]}, indent=1))
PY
