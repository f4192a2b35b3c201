#!/usr/bin/env bash
# Runs on the GPU machine: `unveil serve` on the CUDA backend (demo bag, 256^3 unless DEMO_SIZE says otherwise),
# then the load generator at 1280x720 with 1 and 32 interactive sessions, for each JPEG encoder (nvJPEG, and
# TurboJPEG by UNVEIL_NVJPEG_LIBRARY=none) and number of render workers per GPU. GPU utilisation is sampled
# alongside; /metrics is saved after each run.
set -uo pipefail
gpu=${GPU_DIR:-.gpu}
export LD_LIBRARY_PATH=/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
out=${OUT:-/tmp/unveil-gpu-out}
mkdir -p "$out"
port=18080
demo=${DEMO_SIZE:-256}
configs=${CONFIGS:-"nvjpeg:1 nvjpeg:4 nvjpeg:8 turbojpeg:1 turbojpeg:4"}
summary() {
  python3 - "$@" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
total = {k: v for k, v in d["total"].items() if k != "errorCodes"}
fps = [c["framesPerSecond"] for c in d.get("sessions", d.get("perClient", []))]
print(json.dumps({"total": total, "latencyMs": d["latencyMs"],
                  "perClientFps": [round(min(fps), 1), round(max(fps), 1)] if fps else None}))
PY
}
for config in $configs; do
  enc=${config%%:*}
  workers=${config##*:}
  tag="$enc-w$workers"
  env $([ "$enc" = turbojpeg ] && echo UNVEIL_NVJPEG_LIBRARY=none) bash "$gpu/run" unveil serve --backend cuda \
    --workers-per-gpu "$workers" --io-threads 4 --port $port --demo-size "$demo" --max-sessions-per-client 64 > "$out/serve-$tag.log" 2>&1 &
  server=$!
  for _ in $(seq 1 600); do grep -q "serving" "$out/serve-$tag.log" && break; sleep 0.1; done
  for n in 1 32; do
    nvidia-smi --query-gpu=utilization.gpu --format=csv,noheader,nounits -lms 250 > "$out/util-$tag-$n.txt" 2>/dev/null &
    smi=$!
    bash "$gpu/run" unveil_loadgen --port $port --clients $n --duration 10 --rate 30 --width 1280 --height 720 \
      --threads 4 --out "$out/load-$tag-$n.json" > "$out/loadgen-$tag-$n.log" 2>&1
    kill $smi 2>/dev/null; wait $smi 2>/dev/null
    util=$(awk '{s+=$1; n++} END {if (n) printf "%.0f", s/n}' "$out/util-$tag-$n.txt")
    echo "== $tag, $n session(s), mean GPU utilisation ${util}%"
    summary "$out/load-$tag-$n.json"
    python3 -c "import urllib.request,sys; open(sys.argv[1],'w').write(urllib.request.urlopen('http://127.0.0.1:$port/api/v1/metrics').read().decode())" "$out/metrics-$tag-$n.txt"
  done
  grep -iE "jpeg|backend|error" "$out/serve-$tag.log" | head -4
  kill -TERM $server; wait $server 2>/dev/null
done
