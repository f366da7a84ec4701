#!/usr/bin/env python3
"""Applies the rule of models/MODEL_CARD.md ("Choosing a model") to the outputs
of scripts/validate_model.sh:

    scripts/pick_model.py SHIPPED_DIR CANDIDATE_DIR... [--baseline NAME=DIR ...]

Prints one table (every model on every set), each candidate's admissibility
(no set worse than the shipped model by more than the set's tolerance), the
ranks, and the pick. Baselines are shown, not ranked. Standard library only.
"""
import argparse
import json
import math
import os
import sys

SETS = [  # (file, label, figure, kind)
    ("viewpoint", "synthetic viewpoint", "acc@3", "acc"),
    ("scale", "synthetic scale 2-6x", "acc@3", "acc"),
    ("illumination", "synthetic illumination", "acc@3", "acc"),
    ("real_homography", "graf + EVD", "acc@3", "acc"),
    ("buddha", "buddha held-out", "auc@10", "auc"),
    ("strecha", "strecha_entry_p10", "auc@10", "auc"),
]
SCALE_SET = 1
AUC_TOLERANCE = 3.0
MIN_ACC_TOLERANCE = 0.02
SEEDS = 5


def figures(folder):
    out = []
    for name, _, figure, _ in SETS:
        path = os.path.join(folder, name + ".json")
        if not os.path.exists(path):
            sys.exit(f"{path} is missing: run scripts/validate_model.sh for {folder}")
        with open(path) as f:
            j = json.load(f)
        if len(j) != 1:
            sys.exit(f"{path}: expected one method, got {list(j)}")
        row = next(iter(j.values()))
        out.append((row[figure], row["pairs"] // SEEDS))
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("shipped")
    p.add_argument("candidates", nargs="+")
    p.add_argument("--baseline", action="append", default=[], metavar="NAME=DIR")
    a = p.parse_args()
    shipped = figures(a.shipped)
    cands = [(c, figures(c)) for c in a.candidates]
    tol = []
    for (value, n), (_, _, _, kind) in zip(shipped, SETS):
        if kind == "acc":
            tol.append(max(MIN_ACC_TOLERANCE, 2 * math.sqrt(max(value * (1 - value), 0) / n)))
        else:
            tol.append(AUC_TOLERANCE)
    rows = [("shipped: " + a.shipped, shipped)] + cands
    for b in a.baseline:
        name, _, folder = b.partition("=")
        rows.append(("baseline " + name, figures(folder)))
    print("| model | " + " | ".join(f"{label} {fig}" for _, label, fig, _ in SETS) + " |")
    print("|---" * (len(SETS) + 1) + "|")
    for name, f in rows:
        print(f"| {name} | " + " | ".join(
            f"{v:.3f}" if k == "acc" else f"{v:.1f}" for (v, _), (_, _, _, k) in zip(f, SETS)) + " |")
    print("| tolerance | " + " | ".join(
        f"{t:.3f}" if k == "acc" else f"{t:.1f}" for t, (_, _, _, k) in zip(tol, SETS)) + " |")
    admissible = []
    for name, f in cands:
        worse = [SETS[i][1] for i in range(len(SETS)) if f[i][0] < shipped[i][0] - tol[i]]
        print(f"{name}: " + ("admissible" if not worse else "not admissible (worse on " +
                             ", ".join(worse) + ")"))
        if not worse:
            admissible.append((name, f))
    ranked = [("shipped", shipped)] + admissible
    mean_rank = {}
    for name, f in ranked:
        ranks = []
        for i in range(len(SETS)):
            ranks.append(1 + sum(1 for _, g in ranked if g[i][0] > f[i][0]))
        mean_rank[name] = sum(ranks) / len(ranks)
        print(f"ranks {name}: {ranks} mean {mean_rank[name]:.2f}")
    best = min(ranked, key=lambda r: (mean_rank[r[0]], -r[1][SCALE_SET][0]))
    if best[0] == "shipped":
        print("pick: the shipped model stays")
    else:
        print(f"pick: {best[0]}")


if __name__ == "__main__":
    main()
