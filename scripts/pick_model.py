#!/usr/bin/env python3
"""Applies the rule of models/MODEL_CARD.md ("Choosing a model") to the outputs
of scripts/validate_model.sh:

    scripts/pick_model.py SHIPPED_DIR CANDIDATE_DIR... [--baseline NAME=DIR ...]

Prints one table (every model on every set), each candidate's admissibility
(no set worse than the shipped model by more than the set's tolerance), the
ranks, and the pick. Baselines are shown, not ranked. Standard library only.

A first model of a variant (RCM-Lite) has no predecessor: pass - as
SHIPPED_DIR. Every candidate is then admissible, the lowest mean rank among
them is picked, and it ships only if its synthetic viewpoint acc@3 beats
ORB's (rule 4; needs --baseline orb=DIR).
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
    # Buildings never trained on (issue 47; scripts/make_building_sets.sh): a street
    # of repeated house fronts (lund's last seven registered views) and a stone arch.
    ("lund", "lund street held-out", "auc@10", "auc"),
    ("cyprus", "cyprus arch", "auc@10", "auc"),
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


def print_table(rows):
    print("| model | " + " | ".join(f"{label} {fig}" for _, label, fig, _ in SETS) + " |")
    print("|---" * (len(SETS) + 1) + "|")
    for name, f in rows:
        print(f"| {name} | " + " | ".join(
            f"{v:.3f}" if k == "acc" else f"{v:.1f}" for (v, _), (_, _, _, k) in zip(f, SETS)) + " |")


def rank(ranked):
    """Prints each model's ranks (1 = best per set); returns the lowest mean
    rank, ties to the better scale-set figure."""
    mean_rank = {}
    for name, f in ranked:
        ranks = []
        for i in range(len(SETS)):
            ranks.append(1 + sum(1 for _, g in ranked if g[i][0] > f[i][0]))
        mean_rank[name] = sum(ranks) / len(ranks)
        print(f"ranks {name}: {ranks} mean {mean_rank[name]:.2f}")
    return min(ranked, key=lambda r: (mean_rank[r[0]], -r[1][SCALE_SET][0]))


def first_model(cands, baselines):
    """Rule 4: no predecessor; the pick ships if it beats ORB on synthetic viewpoint."""
    print_table(cands + [("baseline " + name, f) for name, f in baselines])
    orb = dict(baselines).get("orb")
    if orb is None:
        sys.exit("a first model needs --baseline orb=DIR (rule 4: it must beat ORB on synthetic viewpoint)")
    best = rank(cands)
    v, o = best[1][0][0], orb[0][0]
    print(f"pick: {best[0]}; synthetic viewpoint acc@3 {v:.3f} against ORB's {o:.3f}: " +
          ("ships" if v > o else "does not ship"))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("shipped")
    p.add_argument("candidates", nargs="+")
    p.add_argument("--baseline", action="append", default=[], metavar="NAME=DIR")
    a = p.parse_args()
    cands = [(c, figures(c)) for c in a.candidates]
    baselines = []
    for b in a.baseline:
        name, _, folder = b.partition("=")
        baselines.append((name, figures(folder)))
    if a.shipped == "-":
        first_model(cands, baselines)
        return
    shipped = figures(a.shipped)
    tol = []
    for (value, n), (_, _, _, kind) in zip(shipped, SETS):
        if kind == "acc":
            tol.append(max(MIN_ACC_TOLERANCE, 2 * math.sqrt(max(value * (1 - value), 0) / n)))
        else:
            tol.append(AUC_TOLERANCE)
    rows = [("shipped: " + a.shipped, shipped)] + cands
    rows += [("baseline " + name, f) for name, f in baselines]
    print_table(rows)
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
    best = rank(ranked)
    if best[0] == "shipped":
        print("pick: the shipped model stays")
    else:
        print(f"pick: {best[0]}")


if __name__ == "__main__":
    main()
