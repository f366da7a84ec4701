#!/usr/bin/env python3
"""Pose-benchmark pairs (SuperGlue's pairs_with_gt.txt format) from a cameras file.

    scripts/make_pose_pairs.py CAMERAS.txt --output pairs_with_gt.txt [--every 5] [--max-axis-angle 60]
        [--names REGEX] [--model COLMAP_TEXT_MODEL --min-shared-points N]

CAMERAS.txt: a line per image, `NAME WIDTH HEIGHT FX FY CX CY QW QX QY QZ TX TY TZ`
(pinhole, world to camera x = R X + t: ../shared/data/sfm/*/cameras.txt and
../shared/data/multiview/buddha/cameras.txt). With --every N only the views at
positions N, 2N, ... of the name-sorted list are kept (the views that training
holds out: buddha_00005, buddha_00010, ... for N = 5); every pair of kept views
whose optical axes differ by at most --max-axis-angle degrees (a covisibility
proxy for object scenes photographed all around) becomes a line
`name0 name1 0 0 K0(9) K1(9) T_0to1(16)`, T_0to1 mapping camera-0 to camera-1
coordinates, as `rcm eval pose` reads it. --names keeps only the views whose
names match (a scene's held-out views, e.g. 'lund_(2[0-9])'). For a scene walked
through rather than photographed all around (a street), optical axes say little
about overlap: --model (the COLMAP text model the cameras came from) with
--min-shared-points N keeps the pairs that see at least N of its 3-D points in
common. Only the standard library is used.
"""
import argparse
import math
import os
import re
import sys


def rotation(qw, qx, qy, qz):
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if n == 0:
        raise ValueError("zero quaternion")
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def read_cameras(path):
    cams = {}
    with open(path) as f:
        for number, line in enumerate(f, 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            v = line.split()
            if len(v) != 14:
                sys.exit(f"{path}:{number}: expected 14 fields, got {len(v)}")
            try:
                nums = [float(x) for x in v[1:]]
                R = rotation(*nums[6:10])
            except ValueError as e:
                sys.exit(f"{path}:{number}: {e}")
            if v[0] in cams:
                sys.exit(f"{path}:{number}: image {v[0]} given twice")
            fx, fy, cx, cy = nums[2:6]
            cams[v[0]] = ([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], R, nums[10:13])
    if not cams:
        sys.exit(f"{path}: no cameras")
    return cams


def read_observed_points(model):
    """Name -> set of the 3-D point ids an image observes, from images.txt."""
    path = os.path.join(model, "images.txt")
    if not os.path.isfile(path):
        sys.exit(f"{model} has no images.txt (a COLMAP text model)")
    with open(path) as f:
        lines = [l for l in f if l.strip() and not l.startswith("#")]
    seen = {}
    for i in range(0, len(lines) - 1, 2):
        name = " ".join(lines[i].split()[9:])
        v = lines[i + 1].split()
        seen[name] = {v[k] for k in range(2, len(v), 3) if v[k] != "-1"}
    return seen


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("cameras")
    p.add_argument("--output", required=True)
    p.add_argument("--every", type=int, default=1, help="keep the views at positions N, 2N, ...")
    p.add_argument("--max-axis-angle", type=float, default=60.0)
    p.add_argument("--names", help="keep only the views whose names match this regex")
    p.add_argument("--model", help="COLMAP text model of the cameras (for --min-shared-points)")
    p.add_argument("--min-shared-points", type=int, default=0,
                   help="with --model: pairs seeing at least this many 3-D points in common")
    a = p.parse_args()
    if a.min_shared_points > 0 and not a.model:
        sys.exit("--min-shared-points needs --model")
    seen = read_observed_points(a.model) if a.model else None
    if a.every < 1:
        sys.exit("--every must be >= 1")
    cams = read_cameras(a.cameras)
    names = sorted(cams)
    kept = [n for i, n in enumerate(names) if (i + 1) % a.every == 0]
    if a.names:
        kept = [n for n in kept if re.search(a.names, n)]
    lines = []
    for i, n0 in enumerate(kept):
        for n1 in kept[i + 1:]:
            K0, R0, t0 = cams[n0]
            K1, R1, t1 = cams[n1]
            axis = sum(R0[2][k] * R1[2][k] for k in range(3))
            if math.degrees(math.acos(max(-1.0, min(1.0, axis)))) > a.max_axis_angle:
                continue
            if seen is not None and len(seen.get(n0, set()) & seen.get(n1, set())) < a.min_shared_points:
                continue
            # T_0to1 = T1 · T0⁻¹: R = R1·R0ᵀ, t = t1 − R·t0.
            R = [[sum(R1[r][k] * R0[c][k] for k in range(3)) for c in range(3)] for r in range(3)]
            t = [t1[r] - sum(R[r][k] * t0[k] for k in range(3)) for r in range(3)]
            T = [R[0] + [t[0]], R[1] + [t[1]], R[2] + [t[2]], [0, 0, 0, 1]]
            fields = [n0, n1, "0", "0"] + [f"{x:.9g}" for row in K0 + K1 + T for x in row]
            lines.append(" ".join(fields))
    if not lines:
        sys.exit("no pair within --max-axis-angle (and --min-shared-points)")
    with open(a.output, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"{len(lines)} pairs of {len(kept)} views (of {len(names)}) written to {a.output}")


if __name__ == "__main__":
    main()
