#!/usr/bin/env python3
"""A COLMAP text model's cameras in the cameras-file format, with the model's checks.

    scripts/colmap_model_to_cameras.py MODEL_DIR --output cameras.txt [--max-distortion 0.01]

MODEL_DIR holds cameras.txt, images.txt and points3D.txt (an `rcm sfm` output's
sparse/ folder). Writes a line per registered image, sorted by name,
`NAME WIDTH HEIGHT FX FY CX CY QW QX QY QZ TX TY TZ` (pinhole, world to camera),
the format of ../shared/data/sfm/*/cameras.txt that scripts/make_pose_pairs.py
and `rcm sfm --poses` read (pixel centres at integer coordinates: COLMAP's
principal point less 0.5). Cameras must be PINHOLE or SIMPLE_PINHOLE, or
SIMPLE_RADIAL / RADIAL whose coefficients are within --max-distortion (then
taken as pinhole, which the report says): ground truth from a model with real
distortion would be wrong away from the centre. Prints what a reconstruction
is judged by: images registered, points, mean track length, mean reprojection
error. Only the standard library is used.
"""
import argparse
import os
import sys


def read_lines(path):
    with open(path) as f:
        return [l.rstrip("\n") for l in f if l.strip() and not l.startswith("#")]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model")
    p.add_argument("--output", required=True)
    p.add_argument("--max-distortion", type=float, default=0.01,
                   help="largest |k| of a radial camera taken as pinhole")
    a = p.parse_args()
    for f in ("cameras.txt", "images.txt", "points3D.txt"):
        if not os.path.isfile(os.path.join(a.model, f)):
            sys.exit(f"{a.model} has no {f} (a COLMAP text model)")
    cameras, notes = {}, []
    for line in read_lines(os.path.join(a.model, "cameras.txt")):
        v = line.split()
        cid, model, w, h, params = v[0], v[1], int(v[2]), int(v[3]), [float(x) for x in v[4:]]
        if model == "PINHOLE":
            fx, fy, cx, cy = params
        elif model == "SIMPLE_PINHOLE":
            fx, cx, cy = params
            fy = fx
        elif model in ("SIMPLE_RADIAL", "RADIAL"):
            fx, cx, cy = params[:3]
            fy = fx
            k = params[3:]
            if max(abs(x) for x in k) > a.max_distortion:
                sys.exit(f"camera {cid} is {model} with k = {k}: beyond --max-distortion "
                         f"{a.max_distortion}; undistort the photos first (colmap image_undistorter, as scripts/make_building_sets.sh does for lund) or reconstruct with rcm sfm --camera fx,fy,cx,cy (PINHOLE)")
            notes.append(f"camera {cid} {model} k = {', '.join(f'{x:.4g}' for x in k)} taken as pinhole")
        else:
            sys.exit(f"camera {cid}: model {model} is not pinhole or simple radial")
        # COLMAP puts pixel centres at +0.5 (rcm writes keypoints x + 0.5 into its
        # database: sfm/colmap_database.cc); the cameras file has them at integers.
        cameras[cid] = (w, h, fx, fy, cx - 0.5, cy - 0.5)
    lines = read_lines(os.path.join(a.model, "images.txt"))
    out = []
    for i in range(0, len(lines), 2):
        v = lines[i].split()
        q, t, cid, name = v[1:5], v[5:8], v[8], " ".join(v[9:])
        w, h, fx, fy, cx, cy = cameras[cid]
        out.append((name, [str(w), str(h)] + [f"{x:.9g}" for x in (fx, fy, cx, cy)] + q + t))
    out.sort()
    errors, tracks = [], []
    for line in read_lines(os.path.join(a.model, "points3D.txt")):
        v = line.split()
        errors.append(float(v[7]))
        tracks.append((len(v) - 8) // 2)
    with open(a.output, "w") as f:
        for name, fields in out:
            f.write(" ".join([name] + fields) + "\n")
    mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")
    print(f"{len(out)} images registered, {len(errors)} points, mean track length "
          f"{mean(tracks):.2f}, mean reprojection error {mean(errors):.3f} px")
    for n in notes:
        print(n)
    print(f"wrote {a.output}")


if __name__ == "__main__":
    main()
