#!/usr/bin/env python3
"""Hostile HTTP clients for the hardening benchmarks (loopback only, bounded in time).

  bodies   CLIENTS connections, each announcing a BODY_MIB upload without signing in and sending it until the
           server answers or closes; then again, until DURATION seconds have passed.
  secrets  THREADS threads from ADDRESSES loopback source addresses (127.0.0.2 ...) presenting wrong secrets for
           one token id, as fast as they are answered, for DURATION seconds.
  probe    a signed-in client's requests while the others run: a request with a token verified before (every
           50 ms), a small render (every 250 ms) and a fresh token's first request (every second, one token of
           FRESH_TOKENS each); prints each kind's latency percentiles and its answers other than 200.
Each mode prints one JSON object.
"""
import argparse
import http.client
import json
import secrets as random_secrets
import socket
import sys
import threading
import time


def loopback_only(host):
    if not host.startswith("127.") and host != "::1":
        sys.exit(f"{host} is not a loopback address; these clients only target this machine")


def percentile(values, p):
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(p / 100.0 * len(ordered)))]


def bodies(args):
    deadline = time.monotonic() + args.duration
    statuses = {}
    sent_total = [0]
    lock = threading.Lock()
    header = (f"POST /api/v1/volumes?format=nrrd HTTP/1.1\r\nHost: {args.host}\r\n"
              f"Content-Type: application/octet-stream\r\nContent-Length: {args.body_mib << 20}\r\n\r\n").encode()
    chunk = b"\0" * (64 << 10)

    def one():
        while time.monotonic() < deadline:
            status = "none"
            sent = 0
            try:
                with socket.create_connection((args.host, args.port), timeout=10) as s:
                    s.sendall(header)
                    s.setblocking(False)
                    answer = b""
                    while time.monotonic() < deadline and sent < (args.body_mib << 20):
                        try:
                            piece = s.recv(4096)
                            if not piece:
                                break
                            answer += piece
                            if b"\r\n" in answer:
                                break
                        except BlockingIOError:
                            pass
                        try:
                            sent += s.send(chunk)
                        except BlockingIOError:
                            time.sleep(0.001)
                    if answer.startswith(b"HTTP/1.1 "):
                        status = answer[9:12].decode()
            except OSError as e:
                status = type(e).__name__
            with lock:
                statuses[status] = statuses.get(status, 0) + 1
                sent_total[0] += sent

    threads = [threading.Thread(target=one) for _ in range(args.clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(json.dumps({"mode": "bodies", "clients": args.clients, "bodyMiB": args.body_mib,
                      "answers": statuses, "bodyMiBSent": round(sent_total[0] / (1 << 20), 1)}))


def wrong_secrets(args):
    deadline = time.monotonic() + args.duration
    statuses = {}
    lock = threading.Lock()

    def one(index):
        source = f"127.0.0.{2 + index % args.addresses}"
        while time.monotonic() < deadline:
            token = f"unveil_{args.token_id}.{random_secrets.token_urlsafe(32)}"
            try:
                c = http.client.HTTPConnection(args.host, args.port, timeout=30, source_address=(source, 0))
                c.request("GET", "/api/v1/volumes", headers={"Authorization": "Bearer " + token})
                status = str(c.getresponse().status)
                c.close()
            except OSError as e:
                status = type(e).__name__
            with lock:
                statuses[status] = statuses.get(status, 0) + 1

    threads = [threading.Thread(target=one, args=(i,)) for i in range(args.threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(json.dumps({"mode": "secrets", "threads": args.threads, "addresses": args.addresses, "answers": statuses}))


def probe(args):
    fresh = [line.strip() for line in open(args.fresh_tokens) if line.strip()] if args.fresh_tokens else []
    deadline = time.monotonic() + args.duration
    kinds = {"known": [], "render": [], "firstSignIn": []}
    failures = {k: {} for k in kinds}
    render = json.dumps({"volume": "demo-bag", "width": 64, "height": 48,
                         "camera": {"eye": [300, -900, 300], "center": [300, 300, 300]}})

    def timed(kind, token, method, target, body=None):
        start = time.monotonic()
        try:
            c = http.client.HTTPConnection(args.host, args.port, timeout=60)
            headers = {"Authorization": "Bearer " + token}
            if body is not None:
                headers["Content-Type"] = "application/json"
            c.request(method, target, body=body, headers=headers)
            response = c.getresponse()
            response.read()
            status = response.status
            c.close()
        except OSError as e:
            status = type(e).__name__
        elapsed = (time.monotonic() - start) * 1000.0
        if status == 200:
            kinds[kind].append(elapsed)
        else:
            failures[kind][str(status)] = failures[kind].get(str(status), 0) + 1

    def every(period, action):
        while time.monotonic() < deadline:
            start = time.monotonic()
            action()
            time.sleep(max(0.0, period - (time.monotonic() - start)))

    def first_sign_in():
        if fresh:
            timed("firstSignIn", fresh.pop(0), "GET", "/api/v1/volumes")

    threads = [threading.Thread(target=every, args=(0.05, lambda: timed("known", args.token, "GET", "/api/v1/volumes"))),
               threading.Thread(target=every, args=(0.25, lambda: timed("render", args.token, "POST", "/api/v1/render",
                                                                         render))),
               threading.Thread(target=every, args=(1.0, first_sign_in))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    out = {"mode": "probe"}
    for kind, values in kinds.items():
        out[kind] = {"ok": len(values), "p50Ms": percentile(values, 50), "p99Ms": percentile(values, 99),
                     "refused": failures[kind]}
    print(json.dumps(out))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=["bodies", "secrets", "probe"])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--duration", type=float, default=30)
    parser.add_argument("--clients", type=int, default=64)
    parser.add_argument("--body-mib", type=int, default=500)
    parser.add_argument("--threads", type=int, default=60)
    parser.add_argument("--addresses", type=int, default=15)
    parser.add_argument("--token-id", default="")
    parser.add_argument("--token", default="")
    parser.add_argument("--fresh-tokens", default="")
    args = parser.parse_args()
    loopback_only(args.host)
    args.duration = min(args.duration, 600)  # bounded whatever is asked
    {"bodies": bodies, "secrets": wrong_secrets, "probe": probe}[args.mode](args)


if __name__ == "__main__":
    main()
