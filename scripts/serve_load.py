#!/usr/bin/env python3
"""Load test of `rcm serve` (issue 33): N concurrent clients for a while,
mixing good requests (matching a real pair) with bad ones (missing fields,
unknown options, text posing as an image, a decompression bomb, an upload
over the limit, malformed multipart, unknown routes). Standard library only.

Passes (exit 0) when every good request was answered 200 (a 503 is retried
after its Retry-After, as a client should), with the same match count each
time; every bad request got its 4xx with a JSON error; the server's resident
memory at the end is within 25 % + 32 MiB of what it was after the warm-up;
and the server is alive at the end and stops cleanly on SIGTERM.

    python3 scripts/serve_load.py --rcm build/tools/rcm --clients 8 --seconds 60
"""
import argparse
import http.client
import json
import os
import random
import re
import signal
import struct
import subprocess
import sys
import threading
import time
import zlib

BOUNDARY = "rcmloadtestboundary"


def multipart(parts):
    """parts: (name, value bytes, filename or None, content type or None)."""
    body = b""
    for name, value, filename, ctype in parts:
        body += f"--{BOUNDARY}\r\n".encode()
        disposition = f'form-data; name="{name}"'
        if filename is not None:
            disposition += f'; filename="{filename}"'
        body += f"Content-Disposition: {disposition}\r\n".encode()
        if ctype:
            body += f"Content-Type: {ctype}\r\n".encode()
        body += b"\r\n" + value + b"\r\n"
    return body + f"--{BOUNDARY}--\r\n".encode()


def png_claiming(width, height):
    """A PNG signature and an IHDR chunk claiming width x height, nothing else."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + chunk +
            struct.pack(">I", zlib.crc32(chunk)))


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


class Client:
    def __init__(self, host, port):
        self.host, self.port = host, port

    def request(self, method, path, body=None, headers=None, timeout=300):
        conn = http.client.HTTPConnection(self.host, self.port, timeout=timeout)
        try:
            conn.request(method, path, body=body, headers=headers or {})
            r = conn.getresponse()
            return r.status, dict(r.getheaders()), r.read()
        finally:
            conn.close()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rcm", required=True, help="the rcm executable")
    p.add_argument("--images", default="/usr/share/doc/opencv-doc/examples/data",
                   help="folder with graf1.png and graf3.png")
    p.add_argument("--methods", default="rcm,sift", help="methods the server loads")
    p.add_argument("--resize", default="480", help="resize field of the good rcm requests")
    p.add_argument("--clients", type=int, default=8)
    p.add_argument("--seconds", type=float, default=60)
    p.add_argument("--warmup", type=float, default=15,
                   help="seconds after which the memory baseline is taken")
    p.add_argument("--max-upload-mb", type=float, default=4)
    args = p.parse_args()

    graf1 = os.path.join(args.images, "graf1.png")
    graf3 = os.path.join(args.images, "graf3.png")
    if not (os.path.exists(graf1) and os.path.exists(graf3)):
        print(f"SKIPPED: {graf1} / {graf3} not found (apt install opencv-doc)")
        return 77
    image0 = open(graf1, "rb").read()
    image1 = open(graf3, "rb").read()
    methods = args.methods.split(",")

    server = subprocess.Popen(
        [args.rcm, "serve", "--port", "0", "--methods", args.methods, "--workers", "1",
         "--queue", "4", "--max-upload-mb", str(args.max_upload_mb), "--read-timeout", "5",
         "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = server.stdout.readline()
    m = re.search(r"http://([^:/]+):(\d+)/", line)
    if not m:
        print(f"FAILED: rcm serve printed no URL: {line!r} {server.stderr.read()}")
        return 1
    host, port = m.group(1), int(m.group(2))
    print(f"server {m.group(0)} pid {server.pid}; {args.clients} clients for {args.seconds:.0f} s")

    def good(method):
        parts = [("image0", image0, "graf1.png", "image/png"),
                 ("image1", image1, "graf3.png", "image/png"),
                 ("method", method.encode(), None, None)]
        if method.startswith("rcm"):
            parts.append(("resize", args.resize.encode(), None, None))
        return multipart(parts)

    mp = {"Content-Type": f"multipart/form-data; boundary={BOUNDARY}"}
    big = b"\0" * int((args.max_upload_mb + 1) * (1 << 20))
    bad_requests = {
        "missing image1": (400, "POST", "/api/match",
                           multipart([("image0", image0, "a.png", "image/png")]), mp),
        "unknown field": (400, "POST", "/api/match",
                          multipart([("image0", image0, "a.png", "image/png"),
                                     ("image1", image1, "b.png", "image/png"),
                                     ("path", b"/etc/passwd", None, None)]), mp),
        "text as image": (415, "POST", "/api/match",
                          multipart([("image0", image0, "a.png", "image/png"),
                                     ("image1", b"not an image at all", "b.png", "image/png")]),
                          mp),
        "bomb": (413, "POST", "/api/match",
                 multipart([("image0", image0, "a.png", "image/png"),
                            ("image1", png_claiming(60000, 60000), "b.png", "image/png")]), mp),
        "over the upload limit": (413, "POST", "/api/match", big, mp),
        "malformed multipart": (400, "POST", "/api/match", b"--x\r\ngarbage", mp),
        "bad option": (400, "POST", "/api/match",
                       multipart([("image0", image0, "a.png", "image/png"),
                                  ("image1", image1, "b.png", "image/png"),
                                  ("resize", b"-5", None, None)]), mp),
        "unknown route": (404, "GET", "/../../etc/passwd", None, {}),
        "wrong verb": (405, "GET", "/api/match", None, {}),
    }

    lock = threading.Lock()
    stats = {"good": 0, "good_retries": 0, "bad": 0}
    counts = {}
    failures = []
    rss = []
    deadline = time.time() + args.seconds
    start = time.time()

    def client(index):
        rng = random.Random(index)
        c = Client(host, port)
        while time.time() < deadline:
            if rng.random() < 0.5:
                method = rng.choice(methods)
                body = good(method)
                for attempt in range(200):
                    status, headers, data = c.request("POST", "/api/match", body, mp)
                    if status != 503:
                        break
                    with lock:
                        stats["good_retries"] += 1
                    time.sleep(float(headers.get("Retry-After", "1")) * rng.uniform(0.5, 1.0))
                if status != 200:
                    with lock:
                        failures.append(f"good {method}: {status} {data[:200]!r}")
                    continue
                n = json.loads(data)["num_matches"]
                with lock:
                    stats["good"] += 1
                    counts.setdefault(method, set()).add(n)
            else:
                name = rng.choice(sorted(bad_requests))
                want, verb, path, body, headers = bad_requests[name]
                try:
                    status, rheaders, data = c.request(verb, path, body, headers)
                except (ConnectionError, http.client.HTTPException) as e:
                    # The server may close an over-limit upload before reading it all.
                    if name == "over the upload limit":
                        with lock:
                            stats["bad"] += 1
                        continue
                    with lock:
                        failures.append(f"bad '{name}': {e!r}")
                    continue
                ok = status == want or (status == 503 and want != 404 and want != 405)
                try:
                    err = json.loads(data)
                    ok = ok and isinstance(err.get("error"), str) and err.get("status") == status
                except ValueError:
                    ok = False
                with lock:
                    stats["bad"] += 1
                    if not ok:
                        failures.append(f"bad '{name}': {status} (wanted {want}) {data[:200]!r}")

    def sample_memory():
        while time.time() < deadline + 1:
            rss.append((time.time() - start, rss_kib(server.pid)))
            time.sleep(1)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(args.clients)]
    sampler = threading.Thread(target=sample_memory)
    for t in threads + [sampler]:
        t.start()
    for t in threads + [sampler]:
        t.join()

    status, _, body = Client(host, port).request("GET", "/healthz")
    alive = status == 200 and json.loads(body)["status"] == "ok"
    warm = [kib for t, kib in rss if t >= args.warmup] or [kib for _, kib in rss]
    base, end, peak = warm[0], rss[-1][1], max(kib for _, kib in rss)
    server.send_signal(signal.SIGTERM)
    try:
        code = server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.kill()
        code = "hung"

    print(f"good requests answered 200: {stats['good']} ({stats['good_retries']} retries "
          f"after 503); bad requests refused: {stats['bad']}")
    print("match counts per method: " +
          ", ".join(f"{m} {sorted(v)}" for m, v in sorted(counts.items())))
    print(f"resident memory: {base / 1024:.0f} MiB after {args.warmup:.0f} s, "
          f"{end / 1024:.0f} MiB at the end, peak {peak / 1024:.0f} MiB")
    print("memory samples (s, MiB): " +
          " ".join(f"{t:.0f}:{kib / 1024:.0f}" for t, kib in rss[::5]))
    if any(len(v) != 1 for v in counts.values()):
        failures.append("the same good request gave different match counts")
    if stats["good"] == 0 or stats["bad"] == 0:
        failures.append("no good or no bad requests were answered")
    if end > base * 1.25 + 32 * 1024:
        failures.append(f"memory grew from {base} KiB to {end} KiB")
    if not alive:
        failures.append("/healthz did not answer ok at the end")
    if code != 0:
        failures.append(f"rcm serve exited with {code} on SIGTERM")
    for f in failures[:20]:
        print("FAILED:", f)
    print("PASSED" if not failures else f"FAILED ({len(failures)} problems)")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
