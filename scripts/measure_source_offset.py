#!/usr/bin/env python3
"""Measures the source offset of a set of RCM weights (MatcherOptions::source_offset).

RCM's fine stage reads the source at the stride-2 feature cell of each keypoint,
so its target estimate belongs to a source point that depends on whether the
keypoint is the even or the odd pixel of that cell. On pairs with a known
homography (HPatches layout: SEQ/1.png, SEQ/2.png, SEQ/H_1_2, as `rcm
synth-pairs` writes them), this matches each pair with the points as detected,
pulls each match's target error back into source pixels through the local
affine map of the truth, and prints the median of that residual by the parity of
the source pixel, x and y, for matches within --within px. The two medians,
pooled over x and y, are the offset to store with `rcm export --source-offset
EVEN,ODD` (models/MODEL_CARD.md, "Source offset").

Pairs are matched at their own size (no resize), so that caller pixels are the
network's. Use a design set (e.g. `rcm synth-pairs --split train`), not the
validation sets a model is chosen on.

  scripts/measure_source_offset.py SET [SET ...] [--method rcm|rcm-lite] [--weights W]
"""
import argparse
import glob
import os
import sys

import cv2
import numpy as np


def warp(H, p):
    q = np.c_[p, np.ones(len(p))] @ H.T
    return q[:, :2] / q[:, 2:]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sets", nargs="+", help="folders of SEQ/1.png, SEQ/2.png, SEQ/H_1_2")
    ap.add_argument("--method", default="rcm", choices=["rcm", "rcm-lite"])
    ap.add_argument("--weights", help="default: the shipped model of --method")
    ap.add_argument("--within", type=float, default=3.0,
                    help="matches whose target error is below this many px (default 3)")
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--module", help="folder of the rcm Python module (default: build/python)")
    a = ap.parse_args()
    sys.path.insert(0, a.module or os.path.join(os.path.dirname(__file__), "..", "build", "python"))
    import rcm

    kw = {"weights": a.weights} if a.weights else {}
    # The points as detected, one pass (no zoom: its crop's points are not the source's).
    m = rcm.Matcher(method=a.method, threads=a.threads, zoom_gap=0, source_offset=(0, 0), **kw)
    seqs = [s for d in a.sets for s in sorted(glob.glob(os.path.join(d, "*")))
            if os.path.isfile(os.path.join(s, "H_1_2"))]
    if not seqs:
        sys.exit(f"no SEQ/H_1_2 under {' '.join(a.sets)}")
    residuals, parities = [], []
    for seq in seqs:
        i0 = cv2.imread(os.path.join(seq, "1.png"), cv2.IMREAD_GRAYSCALE)
        i1 = cv2.imread(os.path.join(seq, "2.png"), cv2.IMREAD_GRAYSCALE)
        if i0 is None or i1 is None:
            sys.exit(f"{seq}: 1.png or 2.png missing or unreadable")
        H = np.loadtxt(os.path.join(seq, "H_1_2"))
        r = m.match(i0, i1)
        p0 = np.asarray(r.points0, np.float64).reshape(-1, 2)
        p1 = np.asarray(r.points1, np.float64).reshape(-1, 2)
        if len(p0) == 0:
            continue
        s, t, G = (p1, p0, np.linalg.inv(H)) if r.switched else (p0, p1, H)
        ok = np.linalg.norm(t - warp(G, s), axis=1) < a.within
        if not ok.any():
            continue
        s, t = s[ok], t[ok]
        # Local affine map of the truth at each source point (central differences).
        jx = warp(G, s + [0.5, 0]) - warp(G, s - [0.5, 0])
        jy = warp(G, s + [0, 0.5]) - warp(G, s - [0, 0.5])
        J = np.stack([jx, jy], 2)
        residuals.append(np.linalg.solve(J, (t - warp(G, s))[..., None])[..., 0])
        parities.append(np.round(s).astype(int) % 2)
    if not residuals:
        sys.exit("no match within --within px in any pair")
    R, P = np.concatenate(residuals), np.concatenate(parities)
    print(f"{len(seqs)} pairs, {len(R)} matches within {a.within:g} px")
    offset = []
    for parity, name in ((0, "even"), (1, "odd")):
        per_axis = [np.median(R[P[:, ax] == parity, ax]) for ax in (0, 1)]
        pooled = np.median(np.concatenate([R[P[:, ax] == parity, ax] for ax in (0, 1)]))
        print(f"{name}: median residual x {per_axis[0]:+.3f}, y {per_axis[1]:+.3f}, "
              f"pooled {pooled:+.3f} px (n = {(P == parity).sum()})")
        offset.append(pooled)
    print(f"--source-offset {offset[0]:.2f},{offset[1]:.2f}")


if __name__ == "__main__":
    main()
