#!/usr/bin/env python3
"""AUROC of Δ-Net's score fused with the non-learned scores, per kind of
partial map, from the evaluation_points.csv files that
scripts/prior_eval.sh's runs write (`scage anomalies --evaluate`).

    scripts/fuse_scores.py OUT NAME[,NAME...]

For each run OUT/<scene>/<kind>/<NAME>/evaluation_points.csv it scores every
point by each fusion below and prints the mean AUROC over scenes per kind
(label: `positive`, within 15 cm of unseen GT surface), so a fusion can be
compared with Δ-Net alone on the same maps. `s` is the policy's score
(column `score`), `u` the unknown-neighbourhood score, `q` local sparsity;
mm() is min-max over the map's points, rank() the average rank.

The AUROC is the Mann-Whitney statistic with ties counted one half, as
`scage::jobs::anomalies::auroc`; the `delta` row therefore equals
prior_table.py's AUROC of NAME on the same runs.
"""
import csv
import sys
from pathlib import Path


def average_ranks(v):
    """1-based ranks, ties sharing their average rank."""
    order = sorted(range(len(v)), key=lambda i: v[i])
    ranks = [0.0] * len(v)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and v[order[j + 1]] == v[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def auroc(score, label):
    pos = sum(label)
    neg = len(label) - pos
    if pos == 0 or neg == 0:
        return None
    r = sum(rk for rk, l in zip(average_ranks(score), label) if l)
    return (r - pos * (pos + 1) / 2) / (pos * neg)


def mm(v):
    lo, hi = min(v), max(v)
    return [(x - lo) / (hi - lo) if hi > lo else 0.0 for x in v]


def rank(v):
    """Average ranks scaled to [0, 1]."""
    return [(r - 1) / max(len(v) - 1, 1) for r in average_ranks(v)]


FUSIONS = {
    "delta": lambda s, u, q: s,
    "0.75 mm(s) + 0.25 mm(u)": lambda s, u, q: [
        0.75 * a + 0.25 * b for a, b in zip(mm(s), mm(u))
    ],
    "0.5 mm(s) + 0.5 mm(u)": lambda s, u, q: [
        0.5 * a + 0.5 * b for a, b in zip(mm(s), mm(u))
    ],
    "mm(s) · mm(u)": lambda s, u, q: [a * b for a, b in zip(mm(s), mm(u))],
    "rank(s) + rank(u)": lambda s, u, q: [a + b for a, b in zip(rank(s), rank(u))],
    "rank(s) + rank(q)": lambda s, u, q: [a + b for a, b in zip(rank(s), rank(q))],
    "unknown": lambda s, u, q: u,
    "sparsity": lambda s, u, q: q,
}


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: fuse_scores.py OUT NAME[,NAME...]")
    out, names = Path(sys.argv[1]), sys.argv[2].split(",")
    kinds = ["spin4", "frontier30", "frontier100"]
    print("| score | " + " | ".join(f"{n} {k}" for n in names for k in kinds) + " |")
    print("|---|" + "---|" * (len(names) * len(kinds)))
    table = {f: {} for f in FUSIONS}
    counts = {}
    for name in names:
        for kind in kinds:
            files = sorted(out.glob(f"*/{kind}/{name}/evaluation_points.csv"))
            counts[(name, kind)] = len(files)
            sums = {f: [] for f in FUSIONS}
            for path in files:
                with path.open() as fh:
                    rows = list(csv.DictReader(fh))
                s = [float(r["score"]) for r in rows]
                u = [float(r["unknown_neighbourhood"]) for r in rows]
                q = [float(r["sparsity"]) for r in rows]
                label = [r["positive"] == "1" for r in rows]
                for f, fuse in FUSIONS.items():
                    a = auroc(fuse(s, u, q), label)
                    if a is not None:
                        sums[f].append(a)
            for f in FUSIONS:
                v = sums[f]
                table[f][(name, kind)] = sum(v) / len(v) if v else None
    for f in FUSIONS:
        cells = [table[f][(n, k)] for n in names for k in kinds]
        print(f"| {f} | " + " | ".join("–" if c is None else f"{c:.3f}" for c in cells) + " |")
    print()
    print("maps per cell: " + ", ".join(f"{n} {k} {counts[(n, k)]}" for n in names for k in kinds))


if __name__ == "__main__":
    main()
