#!/usr/bin/env python3
"""A session measured by a client that uses no project code: Python's `websockets` library (Debian's
python3-websockets) and the wire format of protocol/PROTOCOL.md alone.

It opens the demo bag at WIDTHxHEIGHT, double-clicks the visible tip of the shuriken behind the mugs (the lens
opens there, its path automatic), then orbits the camera at RATE commands a second for DURATION seconds, and prints
one JSON object: frames a second, and command-to-frame latency percentiles (from a command's sending to the first
frame whose header names it, or a later command, as applied). Loopback only; bounded in time.

usage: bench/loadgen/ws_lens_client.py --port PORT [--width 640] [--height 480] [--rate 30] [--duration 30]
"""
import argparse
import asyncio
import json
import struct
import sys
import time

import websockets

FRAME_MAGIC = 0x31465655  # "UVF1"
SHURIKEN_TIP = (475.0 / 800.0, 319.0 / 600.0)  # where it shows in the default view, as fractions of 4:3
ORBIT_DEGREES = 0.8


def percentile(values, p):
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(p / 100.0 * len(ordered)))]


async def run(args):
    uri = f"ws://{args.host}:{args.port}/api/v1/session"
    sent = {}  # command id -> time sent
    latencies = []
    frames = 0
    lens_open = asyncio.Event()
    next_id = 1

    async with websockets.connect(uri, max_size=64 << 20) as ws:
        hello = json.loads(await ws.recv())
        if hello.get("type") != "hello":
            sys.exit(f"expected hello, got {hello.get('type')}")
        await ws.send(json.dumps({"type": "open", "id": next_id, "volume": "demo-bag", "width": args.width,
                                  "height": args.height}))
        next_id += 1
        px = [round(0.5 * args.width + (SHURIKEN_TIP[0] - 0.5) * 4.0 / 3.0 * args.height),
              round(args.height * SHURIKEN_TIP[1])]
        await ws.send(json.dumps({"type": "lens.select", "id": next_id, "px": px}))
        next_id += 1
        start = time.monotonic()
        deadline = start + args.duration

        async def reader():
            nonlocal frames
            async for message in ws:
                now = time.monotonic()
                if isinstance(message, bytes):
                    if len(message) < 48 or struct.unpack_from("<I", message, 0)[0] != FRAME_MAGIC:
                        continue
                    last_command = struct.unpack_from("<Q", message, 16)[0]
                    frames += 1
                    for command in [c for c in sent if c <= last_command]:
                        latencies.append((now - sent.pop(command)) * 1000.0)
                else:
                    reply = json.loads(message)
                    if reply.get("type") == "picked":
                        lens_open.set()
                    elif reply.get("type") == "error":
                        sent.pop(reply.get("id"), None)
                if now >= deadline:
                    return

        async def writer():
            nonlocal next_id
            try:
                await asyncio.wait_for(lens_open.wait(), timeout=10)
            except asyncio.TimeoutError:
                sys.exit("the lens did not open")
            period = 1.0 / args.rate
            while time.monotonic() < deadline:
                sent[next_id] = time.monotonic()
                await ws.send(json.dumps({"type": "camera", "id": next_id, "orbit": [ORBIT_DEGREES, 0.0]}))
                next_id += 1
                await asyncio.sleep(period)

        read = asyncio.create_task(reader())
        await writer()
        try:
            await asyncio.wait_for(read, timeout=5)
        except asyncio.TimeoutError:
            read.cancel()
        elapsed = time.monotonic() - start
    print(json.dumps({"client": "python websockets " + websockets.__version__, "width": args.width,
                      "height": args.height, "seconds": round(elapsed, 1), "framesPerSecond": round(frames / elapsed, 2),
                      "latencyMs": {"p50": percentile(latencies, 50), "p95": percentile(latencies, 95),
                                    "p99": percentile(latencies, 99), "samples": len(latencies)}}))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--rate", type=float, default=30)
    parser.add_argument("--duration", type=float, default=30)
    args = parser.parse_args()
    if not args.host.startswith("127.") and args.host != "::1":
        sys.exit(f"{args.host} is not a loopback address; this client only targets this machine")
    args.duration = min(args.duration, 600)
    asyncio.run(run(args))


if __name__ == "__main__":
    main()
