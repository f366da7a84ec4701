#!/usr/bin/env python3
"""Match two images through a running `rcm serve` with the standard library
only (no requests, no numpy):

    python3 python/examples/serve_client.py IMAGE0 IMAGE1 [--url http://127.0.0.1:8080] [--method sift]

Prints the match count, the inliers and the first matches; exits 1 with the
server's message when it refuses the request.
"""
import argparse
import json
import mimetypes
import os
import sys
import urllib.error
import urllib.request
import uuid


def match(url, image0, image1, **fields):
    """POSTs the two files and the option fields; returns the answer as a dict."""
    boundary = uuid.uuid4().hex
    body = b""
    for name, path in (("image0", image0), ("image1", image1)):
        ctype = mimetypes.guess_type(path)[0] or "application/octet-stream"
        with open(path, "rb") as f:
            data = f.read()
        body += (f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; "
                 f"filename=\"{os.path.basename(path)}\"\r\nContent-Type: {ctype}\r\n\r\n"
                 ).encode() + data + b"\r\n"
    for name, value in fields.items():
        body += (f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"\r\n\r\n"
                 f"{value}\r\n").encode()
    body += f"--{boundary}--\r\n".encode()
    request = urllib.request.Request(
        url.rstrip("/") + "/api/match", data=body, method="POST",
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
    with urllib.request.urlopen(request, timeout=600) as r:
        return json.load(r)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("image0")
    p.add_argument("image1")
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--method", default="rcm")
    p.add_argument("--ransac", default="homography", choices=["homography", "fundamental", "none"])
    args = p.parse_args()
    try:
        a = match(args.url, args.image0, args.image1, method=args.method, ransac=args.ransac)
    except urllib.error.HTTPError as e:
        print(f"refused: HTTP {e.code}: {json.load(e).get('error')}", file=sys.stderr)
        return 1
    r = a["ransac"]
    print(f"{a['method']}: {a['num_matches']} matches, {r.get('num_inliers', '-')} {r['model']} "
          f"inliers, {a['timings']['match_s']:.3f} s, source image {a['source_image']}")
    for x0, y0, x1, y1, c in a["matches"][:5]:
        print(f"  ({x0:.1f}, {y0:.1f}) -> ({x1:.1f}, {y1:.1f})  {c:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
