#!/usr/bin/env bash
# Runs on the GPU machine: `unveil serve` on the CUDA backend with the 512^3 demo bag, then the load generator
# at 1280x720 with 1 and 32 interactive sessions, with nvJPEG and with TurboJPEG (UNVEIL_NVJPEG_LIBRARY=none).
set -uo pipefail
out=${OUT:-/tmp/unveil-gpu-out}
mkdir -p "$out"
port=18080
for enc in nvjpeg turbojpeg; do
  env $([ "$enc" = turbojpeg ] && echo UNVEIL_NVJPEG_LIBRARY=none) bash .gpu/run unveil serve --backend cuda \
    --port $port --demo-size 512 > "$out/serve-$enc.log" 2>&1 &
  server=$!
  for _ in $(seq 1 300); do grep -q "serving" "$out/serve-$enc.log" && break; sleep 0.1; done
  for n in 1 32; do
    bash .gpu/run unveil_loadgen --port $port --clients $n --duration 10 --rate 30 --width 1280 --height 720 \
      --out "$out/load-$enc-$n.json" > /dev/null 2>&1
    echo "== $enc, $n session(s)"; python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(json.dumps({k: v for k, v in d.items() if k != 'sessions'})[:1500])" "$out/load-$enc-$n.json"
  done
  grep -iE "jpeg|backend" "$out/serve-$enc.log" | head -3
  kill -TERM $server; wait $server 2>/dev/null
done
