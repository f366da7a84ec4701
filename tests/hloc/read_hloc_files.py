#!/usr/bin/env python3
"""Reads back, with h5py, the hloc files `rcm match --pairs --hloc` writes
(issue 32), the way hloc reads them: features.h5 (keypoints, image_size per
image name, '/' in a name making nested groups) and matches.h5 (matches0 and
matching_scores0 under hloc's pair key, each name's '/' replaced by '-').
Every match kept must be one of the match file's matches (within the 1.5 px
merge radius), one-to-one, in range.

    python3 tests/hloc/read_hloc_files.py --rcm build/tools/rcm --work DIR [--method sift]

Exit status 0: passed; 1: failed; 77: skipped (no h5py or no opencv-doc images).
"""
import argparse
import os
import shutil
import subprocess
import sys

try:
    import h5py
    import numpy as np
except ImportError as e:
    print(f"SKIPPED: {e} (apt install python3-h5py)")
    sys.exit(77)


def pair_key(name0, name1):
    """hloc's names_to_pair."""
    return "/".join((name0.replace("/", "-"), name1.replace("/", "-")))


def read_match_file(path):
    rows = [l.split() for l in open(path) if l.strip() and not l.startswith("#")]
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rcm", required=True)
    p.add_argument("--work", required=True)
    p.add_argument("--images", default="/usr/share/doc/opencv-doc/examples/data")
    p.add_argument("--method", default="sift")
    args = p.parse_args()
    needed = ["graf1.png", "graf3.png", "box.png", "box_in_scene.png"]
    if not all(os.path.exists(os.path.join(args.images, n)) for n in needed):
        print(f"SKIPPED: {args.images} lacks {needed} (apt install opencv-doc)")
        return 77
    shutil.rmtree(args.work, ignore_errors=True)
    images = os.path.join(args.work, "images")
    for sub, names in (("db", needed[:2]), ("query", needed[2:])):
        os.makedirs(os.path.join(images, sub))
        for n in names:
            os.symlink(os.path.join(args.images, n), os.path.join(images, sub, n))
    pairs = [("db/graf1.png", "db/graf3.png"), ("query/box.png", "query/box_in_scene.png"),
             ("query/box.png", "db/graf1.png")]
    pairs_file = os.path.join(args.work, "pairs.txt")
    with open(pairs_file, "w") as f:
        f.writelines(f"{a} {b}\n" for a, b in pairs)
    out = os.path.join(args.work, "matches")
    cmd = [args.rcm, "match", "--pairs", pairs_file, "--images", images, "--output-dir", out,
           "--method", args.method, "--hloc"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    print(run.stdout.strip())
    if run.returncode != 0:
        print(f"FAILED: {' '.join(cmd)} exited {run.returncode}: {run.stderr}")
        return 1

    failures = []
    with h5py.File(os.path.join(out, "features.h5"), "r") as features, \
         h5py.File(os.path.join(out, "matches.h5"), "r") as matches:
        names = sorted({n for pair in pairs for n in pair})
        for n in names:
            if n not in features:
                failures.append(f"features.h5 has no group {n}")
                continue
            k = features[n]["keypoints"].__array__()
            size = features[n]["image_size"].__array__()
            if k.dtype != np.float32 or k.ndim != 2 or k.shape[1] != 2:
                failures.append(f"{n}: keypoints {k.dtype} {k.shape}")
            if not (np.all(k >= -0.5) and np.all(k[:, 0] <= size[0]) and np.all(k[:, 1] <= size[1])):
                failures.append(f"{n}: keypoints outside the {size} image")
        if "db" not in features or "graf1.png" not in features["db"]:
            failures.append("'db/graf1.png' is not a nested group db -> graf1.png")
        for a, b in pairs:
            key = pair_key(a, b)
            if key not in matches:
                failures.append(f"matches.h5 has no pair {key}")
                continue
            m0 = matches[key]["matches0"].__array__()
            s0 = matches[key]["matching_scores0"].__array__()
            k0 = features[a]["keypoints"].__array__()
            k1 = features[b]["keypoints"].__array__()
            # rcm's match file of the pair (PairMatchFileName: '/' -> '_').
            match_file = os.path.join(out, f"{a.replace('/', '_')}__{b.replace('/', '_')}.txt")
            if not os.path.exists(match_file):
                failures.append(f"no match file {match_file}")
                continue
            raw = read_match_file(match_file)
            if m0.dtype != np.int32 or m0.shape != (len(k0),) or s0.shape != (len(k0),):
                failures.append(f"{key}: matches0 {m0.dtype} {m0.shape}, scores {s0.shape}, {len(k0)} keypoints")
                continue
            valid = m0 > -1
            j = m0[valid]
            if np.any(j >= len(k1)):
                failures.append(f"{key}: an index past image 1's {len(k1)} keypoints")
                continue
            if len(np.unique(j)) != len(j):
                failures.append(f"{key}: not one-to-one")
            p0, p1 = k0[valid].astype(np.float64), k1[j].astype(np.float64)
            # Each kept match is a raw match, up to the merge radius.
            d0 = np.linalg.norm(p0[:, None, :] - raw[None, :, 0:2], axis=2)
            d1 = np.linalg.norm(p1[:, None, :] - raw[None, :, 2:4], axis=2)
            unexplained = int(np.sum(~np.any((d0 <= 1.5 + 1e-4) & (d1 <= 1.5 + 1e-4), axis=1)))
            if unexplained:
                failures.append(f"{key}: {unexplained} kept matches are none of the file's")
            if not (0.5 * len(raw) <= valid.sum() <= len(raw)):
                failures.append(f"{key}: {valid.sum()} kept of {len(raw)} matches")
            if np.any(s0[valid] <= 0) or np.any(s0[~valid] != 0):
                failures.append(f"{key}: scores do not follow the matches")
            print(f"{key}: {valid.sum()} of {len(raw)} matches kept, {len(k0)} / {len(k1)} keypoints")
    for f in failures:
        print("FAILED:", f)
    print("PASSED" if not failures else "FAILED")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
