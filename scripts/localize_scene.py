#!/usr/bin/env python3
"""Visual localisation on a scene with ground-truth cameras (issue 32).

    python3 scripts/localize_scene.py IMAGES CAMERAS --work DIR \
        [--split loo|alternate|every:N] [--sfm-pairs neighbours:K] [--method sift --method rcm ...] \
        [--maps known,reconstructed] [--resize 640] [--localize-resize auto] [--retrieval K] [--max-error PX] [--pose-refinement views]
        [--localize-args "--max-fine-std 0"] [--rcm build/tools/rcm]

For each fold of the split (loo: each view once the query, the others the
map; alternate: even views the map, odd ones the queries) and each method and
map kind, it runs
    rcm sfm MAP_VIEWS --method M (--poses CAMERAS | --camera fx,fy,cx,cy)
    rcm localize SFM --queries LIST --query-images Q
    rcm eval localize RESULTS CAMERAS [--map SFM] --json
and prints one table, the queries of all folds pooled: recall at
(0.25 m, 2°) / (0.5 m, 5°) / (1 m, 10°) / (1 cm, 1°) / (5 cm, 2°) / (10 cm, 5°),
median errors (a failed query counts as infinitely wrong) and the time per
query. Folders under --work are kept (a rerun reuses finished steps; a map
folder holding an rcm sfm run is resumed, so copying FOLD/sfm/{matches,
keypoints,run.json} from another work folder rebuilds its map without
matching again).
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

THRESHOLDS = [(0.25, 2), (0.5, 5), (1, 10), (0.01, 1), (0.05, 2), (0.1, 5)]


def read_cameras(path):
    cams = []
    for line in open(path):
        line = line.split("#")[0].split()
        if not line:
            continue
        if len(line) != 14:
            sys.exit(f"{path}: expected 14 fields, got {len(line)}")
        cams.append({"name": line[0], "w": int(line[1]), "h": int(line[2]),
                     "k": [float(v) for v in line[3:7]], "q": [float(v) for v in line[7:11]]})
    return cams


def optical_axis(q):
    """The camera's viewing direction in the world (third row of R, world to camera)."""
    w, x, y, z = q
    return (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y))


def neighbour_pairs(cams, names, k, path):
    """Each map view with its k nearest by optical axis among `names`: rcm sfm's pairs
    file. The poses are given for the known-pose maps; the reconstructed maps use the
    same pairs so that both share their matches (hloc builds Aachen's from its model)."""
    axis = {c["name"]: optical_axis(c["q"]) for c in cams}
    pairs = set()
    for a in names:
        near = sorted((n for n in names if n != a),
                      key=lambda n: -sum(u * v for u, v in zip(axis[a], axis[n])))[:k]
        pairs.update(tuple(sorted((a, n))) for n in near)
    with open(path, "w") as f:
        for a, b in sorted(pairs):
            f.write(f"{a} {b}\n")


def folds(cams, split):
    names = [c["name"] for c in cams]
    if split == "alternate":
        return [("alternate", names[0::2], names[1::2])]
    if split.startswith("every:"):
        n = int(split.split(":")[1])
        queries = names[n - 1::n]
        return [(f"every_{n}", [m for m in names if m not in queries], queries)]
    return [(f"loo_{i:02d}", names[:i] + names[i + 1:], [names[i]]) for i in range(len(names))]


def run(cmd, log, fatal=True):
    with open(log, "w") as out:
        rc = subprocess.call(cmd, stdout=out, stderr=subprocess.STDOUT)
    if rc != 0 and fatal:
        sys.exit(f"failed ({rc}): {' '.join(cmd)}\n  see {log}")
    return rc == 0


def link_views(images, names, folder):
    os.makedirs(folder, exist_ok=True)
    for n in names:
        dst = os.path.join(folder, n)
        if not os.path.exists(dst):
            os.symlink(os.path.abspath(os.path.join(images, n)), dst)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("images")
    p.add_argument("cameras")
    p.add_argument("--work", required=True)
    p.add_argument("--split", default="loo",
                   help="loo, alternate, or every:N (the N-th, 2N-th, ... views the queries)")
    p.add_argument("--sfm-pairs", default="exhaustive",
                   help="rcm sfm --pairs (exhaustive, sequential:K), or neighbours:K (a pairs "
                        "file of each map view's K nearest by optical axis)")
    p.add_argument("--method", action="append")
    p.add_argument("--maps", default="known,reconstructed")
    p.add_argument("--resize", default="640", help="rcm sfm --resize (the map's matching size)")
    p.add_argument("--localize-resize", default="auto",
                   help="rcm localize --resize (auto: 640 for rcm and rcm-lite, none for the others)")
    p.add_argument("--rcm", default="build/tools/rcm")
    p.add_argument("--threads", default="2")
    p.add_argument("--retrieval", default=None,
                   help="rcm localize --retrieval (0: every map image; default: its own)")
    p.add_argument("--max-error", default=None, help="rcm localize --max-error (px; default: its own)")
    p.add_argument("--correspondences", default=None,
                   help="rcm localize --correspondences (snap, keypoints; default: its own)")
    p.add_argument("--refine", default=None,
                   help="rcm localize --refine (lk, none; default: its own)")
    p.add_argument("--pose-refinement", default=None,
                   help="rcm localize --pose-refinement (views, none; default: its own)")
    p.add_argument("--view-pairs", default=None,
                   help="rcm localize --view-pairs (correspondences, matches; default: its own)")
    p.add_argument("--localize-args", default="",
                   help="more rcm localize flags, one string (e.g. \"--max-fine-std 0\"); they name the results file")
    a = p.parse_args()
    if not (a.split in ("loo", "alternate") or a.split.startswith("every:")):
        sys.exit(f"--split: {a.split} (loo, alternate, every:N)")
    methods = a.method or ["sift"]
    kinds = a.maps.split(",")
    for k in kinds:
        if k not in ("known", "reconstructed"):
            sys.exit(f"--maps: unknown map kind {k} (known, reconstructed)")
    cams = read_cameras(a.cameras)
    by_name = {c["name"]: c for c in cams}
    ks = {tuple(c["k"]) for c in cams}
    rows = []
    for method in methods:
        for kind in kinds:
            errors, seconds, sfm_seconds = [], [], 0.0
            for fold, map_names, query_names in folds(cams, a.split):
                d = os.path.join(a.work, method, kind, fold)
                views, queries = os.path.join(d, "map_views"), os.path.join(d, "query_views")
                link_views(a.images, map_names, views)
                link_views(a.images, query_names, queries)
                qlist = os.path.join(d, "queries.txt")
                with open(qlist, "w") as f:
                    for n in query_names:
                        c = by_name[n]
                        f.write(f"{n} PINHOLE {c['w']} {c['h']} " + " ".join(map(str, c["k"])) + "\n")
                sfm = os.path.join(d, "sfm")
                if not os.path.exists(os.path.join(sfm, "sparse", "points3D.txt")):
                    # A folder with an rcm sfm run in it (cut short, or its matches
                    # copied from another work folder) is resumed: only the
                    # pairs without a match file are matched.
                    again = "--resume" if os.path.exists(os.path.join(sfm, "run.json")) else "--overwrite"
                    pairs = a.sfm_pairs
                    if pairs.startswith("neighbours:"):
                        pairs = os.path.join(d, "sfm_pairs.txt")
                        neighbour_pairs(cams, map_names, int(a.sfm_pairs.split(":")[1]), pairs)
                    cmd = [a.rcm, "sfm", views, "--output", sfm, "--method", method,
                           "--resize", a.resize, "--threads", a.threads, again, "--pairs", pairs]
                    if kind == "known":
                        cmd += ["--poses", a.cameras]
                    elif len(ks) == 1:
                        cmd += ["--camera", ",".join(map(str, cams[0]["k"]))]
                    else:
                        cmd += ["--camera-per-image"]
                    start = time.time()
                    ok = run(cmd, os.path.join(d, "sfm.log"), fatal=False)
                    sfm_seconds += time.time() - start
                    if not ok:
                        # No map (e.g. COLMAP's mapper found no model): the fold's queries fail.
                        print(f"{method} {kind} {fold}: rcm sfm failed (see {d}/sfm.log); "
                              f"its {len(query_names)} queries count as not localised", file=sys.stderr)
                        errors += [(math.inf, math.inf)] * len(query_names)
                        continue
                tag = ((f"k{a.retrieval}" if a.retrieval else "kdefault") +
                       (f"_s{a.localize_resize}" if a.localize_resize != "auto" else "") + (f"_e{a.max_error}" if a.max_error else "") +
                       (f"_c{a.correspondences}" if a.correspondences else "") +
                       (f"_r{a.refine}" if a.refine else "") +
                       (f"_p{a.pose_refinement}" if a.pose_refinement else "") +
                       (f"_v{a.view_pairs}" if a.view_pairs else "") +
                       ("_x" + "".join(c if c.isalnum() or c in ".-" else "_" for c in a.localize_args)
                        if a.localize_args else ""))
                results = os.path.join(d, f"results_{tag}.txt")
                if not os.path.exists(results):
                    # The map's images: the folder its rcm sfm run recorded.
                    run([a.rcm, "localize", sfm, "--queries", qlist,
                         "--query-images", queries, "--output", results, "--method", method,
                         "--resize", a.localize_resize, "--threads", a.threads,
                         "--overwrite"] + (["--retrieval", a.retrieval] if a.retrieval else []) +
                        (["--max-error", a.max_error] if a.max_error else []) +
                        (["--correspondences", a.correspondences] if a.correspondences else []) +
                        (["--refine", a.refine] if a.refine else []) +
                        (["--pose-refinement", a.pose_refinement] if a.pose_refinement else []) +
                        (["--view-pairs", a.view_pairs] if a.view_pairs else []) +
                        a.localize_args.split(),
                        results + ".stdout", fatal=False)
                    # Exit status 1 with its results and log written: no query localised,
                    # which the evaluation scores; anything else is an error.
                    if not os.path.exists(results + ".log.jsonl"):
                        sys.exit(f"rcm localize failed: see {results}.stdout")
                ev = results + ".eval.json"
                cmd = [a.rcm, "eval", "localize", results, a.cameras, "--json", ev]
                if kind == "reconstructed":
                    cmd += ["--map", sfm]
                run(cmd, results + ".eval.log")
                for q in json.load(open(ev))["queries_detail"]:
                    pe, re = q["position_error_m"], q["rotation_error_deg"]
                    errors.append((math.inf if pe is None else pe, math.inf if re is None else re))
                for line in open(results + ".log.jsonl"):
                    try:
                        seconds.append(json.loads(line)["seconds"])
                    except (ValueError, KeyError):
                        pass
            rows.append((method, kind, errors, seconds, sfm_seconds))
    print(f"| method | map | localised | " + " | ".join(
        (f"{m * 100:g} cm" if m < 1 else f"{m:g} m") + f", {d}°" for m, d in THRESHOLDS) +
          " | median position | median rotation | s / query |")
    print("|---" * (6 + len(THRESHOLDS)) + "|")
    for method, kind, errors, seconds, _ in rows:
        n = len(errors)
        ok = sum(1 for e in errors if math.isfinite(e[0]))
        rec = [100.0 * sum(1 for pe, re in errors if pe <= m and re <= d) / n for m, d in THRESHOLDS]
        pos = sorted(e[0] for e in errors)
        rot = sorted(e[1] for e in errors)
        med = lambda v: v[len(v) // 2] if len(v) % 2 else (v[len(v) // 2 - 1] + v[len(v) // 2]) / 2
        mp, mr = med(pos), med(rot)
        sq = sum(seconds) / len(seconds) if seconds else float("nan")
        print(f"| {method} | {kind} | {ok} / {n} | " + " | ".join(f"{r:.1f}" for r in rec) +
              (f" | {mp:.3f} m | {mr:.2f}° |" if math.isfinite(mp) else " | - | - |") + f" {sq:.2f} |")


if __name__ == "__main__":
    main()
