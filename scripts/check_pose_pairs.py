#!/usr/bin/env python3
"""How well a pose set's ground truth agrees with independent matches.

    scripts/check_pose_pairs.py PAIRS_WITH_GT.txt IMAGES [--max-pairs 40]
    scripts/check_pose_pairs.py PAIRS_WITH_GT.txt IMAGES --matches DIR   # a matcher's files

For each pair of a pose set (SuperGlue's pairs_with_gt.txt format, as
scripts/make_pose_pairs.py writes it), SIFT matches with Lowe's ratio 0.8
(OpenCV) are verified by a fundamental matrix of their own (RANSAC, 1 px),
and those inliers are scored by their Sampson distance, in pixels, to the
epipolar geometry the ground truth gives (F = K1^-T [t]x R K0^-1): matches
that an independent fit finds consistent must also fit the ground truth.
Prints each pair's median and share within 1 px, and over all pairs the
median of the medians: a ground truth that holds gives medians well under a
pixel. Repeated structures can give a wrong independent fit; the share of all
ratio-test matches within 2 px of the ground truth is printed beside it. Needs
python3-opencv and python3-numpy (Debian's).

With --matches DIR (the match files of `rcm match --pairs PAIRS --images IMAGES
--output-dir DIR`, text format) the matcher's own matches are scored instead,
against the ground truth alone: per pair the share within 2 px, the view
switcher's choice, and the confidence of the right and the wrong matches;
over all pairs the same, pooled. This is how the model card looks at what RCM
does on lund's repeated house fronts.
"""
import argparse
import os
import sys

import cv2
import numpy as np


def read_pairs(path):
    pairs = []
    with open(path) as f:
        for number, line in enumerate(f, 1):
            v = line.split()
            if not v or v[0].startswith("#"):
                continue
            if len(v) != 38:
                sys.exit(f"{path}:{number}: expected 38 fields, got {len(v)}")
            nums = np.array([float(x) for x in v[4:]])
            pairs.append((v[0], v[1], nums[:9].reshape(3, 3), nums[9:18].reshape(3, 3),
                          nums[18:].reshape(4, 4)))
    return pairs


def sampson(F, x0, x1):
    h0 = np.hstack([x0, np.ones((len(x0), 1))])
    h1 = np.hstack([x1, np.ones((len(x1), 1))])
    Fx0 = h0 @ F.T
    Ftx1 = h1 @ F
    num = np.sum(h1 * Fx0, axis=1) ** 2
    den = Fx0[:, 0] ** 2 + Fx0[:, 1] ** 2 + Ftx1[:, 0] ** 2 + Ftx1[:, 1] ** 2
    return np.sqrt(num / np.maximum(den, 1e-12))


def fundamental(K0, K1, T):
    R, t = T[:3, :3], T[:3, 3]
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    return np.linalg.inv(K1).T @ tx @ R @ np.linalg.inv(K0)


def read_match_file(path):
    switched, rows = None, []
    with open(path) as f:
        for line in f:
            if line.startswith("# switched:"):
                switched = line.split(":", 1)[1].strip() == "true"
            elif line.strip() and not line.startswith("#"):
                rows.append([float(x) for x in line.split()])
    return switched, np.array(rows).reshape(-1, 5)


def safe(name):
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)


def score_match_files(pairs, folder):
    right_conf, wrong_conf, shares, n_switched, n = [], [], [], 0, 0
    for n0, n1, K0, K1, T in pairs:
        path = os.path.join(folder, f"{safe(n0)}__{safe(n1)}.txt")
        if not os.path.isfile(path):
            print(f"{n0} {n1}: no match file {path}")
            continue
        switched, m = read_match_file(path)
        n += 1
        n_switched += bool(switched)
        if len(m) == 0:
            print(f"{n0} {n1}: no matches")
            shares.append(0.0)
            continue
        d = sampson(fundamental(K0, K1, T), m[:, :2], m[:, 2:4])
        ok = d < 2
        shares.append(ok.mean())
        right_conf += list(m[ok, 4])
        wrong_conf += list(m[~ok, 4])
        # The turn about the optical axis between the views (roll), which a matcher
        # without rotation invariance does not undo.
        roll = np.degrees(np.arctan2(T[1, 0], T[0, 0]))
        print(f"{n0} {n1}: roll {roll:+.0f} deg, {len(m)} matches, {ok.mean():.0%} within 2 px, switched "
              f"{'yes' if switched else 'no'}, confidence right {np.median(m[ok, 4]) if ok.any() else 0:.2f}"
              f" / wrong {np.median(m[~ok, 4]) if (~ok).any() else 0:.2f} (medians)")
    if n:
        q = lambda xs: "/".join(f"{np.quantile(xs, p):.2f}" for p in (0.25, 0.5, 0.75)) if xs else "-"
        print(f"{n} pairs: median share within 2 px {np.median(shares):.0%}, switched {n_switched}; "
              f"confidence quartiles right {q(right_conf)}, wrong {q(wrong_conf)} "
              f"({len(right_conf)} right, {len(wrong_conf)} wrong)")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("pairs")
    p.add_argument("images")
    p.add_argument("--max-pairs", type=int, default=40, help="an even sample of the pairs")
    p.add_argument("--matches", help="score these match files (rcm match --pairs) instead of SIFT")
    a = p.parse_args()
    pairs = read_pairs(a.pairs)
    if not pairs:
        sys.exit(f"{a.pairs}: no pairs")
    if a.matches:
        score_match_files(pairs, a.matches)
        return
    if len(pairs) > a.max_pairs:
        pairs = [pairs[i * len(pairs) // a.max_pairs] for i in range(a.max_pairs)]
    sift = cv2.SIFT_create(4096)
    cache = {}

    def features(name):
        if name not in cache:
            image = cv2.imread(os.path.join(a.images, name), cv2.IMREAD_GRAYSCALE)
            if image is None:
                sys.exit(f"cannot read {os.path.join(a.images, name)}")
            cache[name] = sift.detectAndCompute(image, None)
        return cache[name]

    medians = []
    for n0, n1, K0, K1, T in pairs:
        k0, d0 = features(n0)
        k1, d1 = features(n1)
        knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d0, d1, k=2)
        good = [m for m, n in (x for x in knn if len(x) == 2) if m.distance < 0.8 * n.distance]
        if len(good) < 8:
            print(f"{n0} {n1}: {len(good)} SIFT matches, not scored")
            continue
        x0 = np.array([k0[m.queryIdx].pt for m in good])
        x1 = np.array([k1[m.trainIdx].pt for m in good])
        F = fundamental(K0, K1, T)
        d_all = sampson(F, x0, x1)
        _, mask = cv2.findFundamentalMat(x0, x1, cv2.FM_RANSAC, 1.0, 0.999)
        if mask is None or mask.sum() < 8:
            print(f"{n0} {n1}: {len(good)} SIFT matches, no independent fit")
            continue
        d = d_all[mask.ravel() > 0]
        medians.append(np.median(d))
        print(f"{n0} {n1}: {len(good)} SIFT matches, {len(d)} fit by their own F: median "
              f"{np.median(d):.2f} px to the ground truth, {np.mean(d < 1):.0%} within 1 px; "
              f"all matches {np.mean(d_all < 2):.0%} within 2 px")
    if medians:
        print(f"{len(medians)} pairs scored: median of medians {np.median(medians):.2f} px "
              f"(worst {max(medians):.2f})")


if __name__ == "__main__":
    main()
