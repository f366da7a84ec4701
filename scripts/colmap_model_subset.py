#!/usr/bin/env python3
"""A COLMAP text model restricted to some of its images (for training packs that must not see
validation views): images.txt keeps the named images, points3D.txt keeps the observations in them
and the points still seen by two of them; cameras.txt is copied.

  colmap_model_subset.py MODEL_TXT --names REGEX --output OUT_DIR
  (e.g. --names 'lund_(0[1-9]|1[0-4])\\.' : lund's training views that the model registered)
"""
import argparse
import os
import re
import shutil
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", help="folder with cameras.txt, images.txt, points3D.txt")
    ap.add_argument("--names", required=True, help="regular expression an image name must match (re.search)")
    ap.add_argument("--output", required=True, help="folder to write (must not be the model's)")
    args = ap.parse_args()
    if os.path.realpath(args.output) == os.path.realpath(args.model):
        sys.exit("colmap_model_subset: --output is the input model; give another folder")
    for f in ("cameras.txt", "images.txt", "points3D.txt"):
        if not os.path.isfile(os.path.join(args.model, f)):
            sys.exit(f"colmap_model_subset: {os.path.join(args.model, f)} missing")
    pattern = re.compile(args.names)
    os.makedirs(args.output, exist_ok=True)
    shutil.copy(os.path.join(args.model, "cameras.txt"), os.path.join(args.output, "cameras.txt"))
    with open(os.path.join(args.model, "images.txt")) as f:
        lines = [l.rstrip("\n") for l in f]
    comments = [l for l in lines if l.startswith("#")]
    data = [l for l in lines if not l.startswith("#")]
    kept_ids, out = set(), []
    i = 0
    while i < len(data):
        head = data[i]
        if not head.strip():
            i += 1
            continue
        pts = data[i + 1] if i + 1 < len(data) else ""
        fields = head.split()
        if len(fields) < 10:
            sys.exit(f"colmap_model_subset: images.txt: a corrupt image line: {head[:80]!r}")
        if pattern.search(fields[9]):
            kept_ids.add(fields[0])
            out += [head, pts]
        i += 2
    if not kept_ids:
        sys.exit(f"colmap_model_subset: no image name matches {args.names!r}")
    kept_points, dropped, alive = 0, 0, set()
    with open(os.path.join(args.model, "points3D.txt")) as f, open(os.path.join(args.output, "points3D.txt"), "w") as g:
        for l in f:
            if l.startswith("#") or not l.strip():
                g.write(l)
                continue
            t = l.split()
            track = [(t[k], t[k + 1]) for k in range(8, len(t), 2) if t[k] in kept_ids]
            if len(track) < 2:
                dropped += 1
                continue
            kept_points += 1
            alive.add(t[0])
            g.write(" ".join(t[:8] + [x for obs in track for x in obs]) + "\n")
    # 2-D points of a dropped 3-D point become unmatched (-1), as COLMAP writes them.
    for k in range(1, len(out), 2):
        t = out[k].split()
        for j in range(2, len(t), 3):
            if t[j] != "-1" and t[j] not in alive:
                t[j] = "-1"
        out[k] = " ".join(t)
    with open(os.path.join(args.output, "images.txt"), "w") as f:
        f.write("\n".join(comments + out) + "\n")
    print(f"colmap_model_subset: {len(kept_ids)} images, {kept_points} points kept ({dropped} seen by fewer than two "
          f"kept images dropped, their 2-D points unmatched) -> {args.output}")


if __name__ == "__main__":
    main()
