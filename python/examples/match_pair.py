#!/usr/bin/env python3
"""Match two images with rcm, draw the matches with OpenCV-Python and
estimate a homography with cv2.findHomography.

    python3 python/examples/match_pair.py IMG0 IMG1 [--method rcm|rcm-lite|sift|orb|akaze]
        [--weights W.safetensors] [--out matches.png]

Defaults to OpenCV's graffiti pair (apt install opencv-doc) and the shipped model.
"""
import argparse

import cv2
import numpy as np

import rcm

DATA = "/usr/share/doc/opencv-doc/examples/data"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("image0", nargs="?", default=f"{DATA}/graf1.png")
    p.add_argument("image1", nargs="?", default=f"{DATA}/graf3.png")
    p.add_argument("--method", default="rcm")
    p.add_argument("--weights", default=None)
    p.add_argument("--out", default="matches.png")
    args = p.parse_args()

    img0 = cv2.imread(args.image0, cv2.IMREAD_COLOR)
    img1 = cv2.imread(args.image1, cv2.IMREAD_COLOR)
    if img0 is None or img1 is None:
        raise SystemExit(f"cannot read {args.image0 if img0 is None else args.image1}")
    matcher = rcm.Matcher(method=args.method, weights=args.weights)
    m = matcher.match(img0, img1)  # BGR arrays; gray, float32 and paths work too
    print(f"{len(m)} matches ({matcher.method}), switched: {m.switched}")
    if len(m) < 4:
        raise SystemExit("too few matches for a homography")

    H, inliers = cv2.findHomography(m.points0, m.points1, cv2.RANSAC, 3.0)
    inliers = inliers.ravel().astype(bool)
    print(f"homography with {inliers.sum()} inliers:\n{np.array2string(H, precision=4)}")

    kp0 = [cv2.KeyPoint(float(x), float(y), 4) for x, y in m.points0]
    kp1 = [cv2.KeyPoint(float(x), float(y), 4) for x, y in m.points1]
    good = [cv2.DMatch(i, i, 0) for i in np.flatnonzero(inliers)]
    picture = cv2.drawMatches(img0, kp0, img1, kp1, good, None, matchColor=(0, 200, 0),
                              flags=cv2.DrawMatchesFlags_NOT_DRAW_SINGLE_POINTS)
    cv2.imwrite(args.out, picture)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
