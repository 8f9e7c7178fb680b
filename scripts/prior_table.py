#!/usr/bin/env python3
"""Markdown tables of scripts/prior_eval.sh's runs: per kind of partial map
and depth (clean / noisy), AUROC and average precision of each weights' |Δ|
beside the unknown-neighbourhood and sparsity scores, the mean over the
held-out procedural seeds, and issue 13's bar for that mean:
max(0.85, better non-learned + min(0.10, half its distance to 1))."""
import json
import sys
from pathlib import Path

out = Path(sys.argv[1])
runs = {}  # (kind, noisy) -> scene -> name -> auroc dict
for f in sorted(out.glob("*/*/*/scores.json")):
    scene, kind, name = f.parts[-4], f.parts[-3], f.parts[-2]
    noisy = name.endswith("-noise")
    name = name.removesuffix("-noise")
    a = json.loads(f.read_text()).get("auroc")
    if a:
        runs.setdefault((kind, noisy), {}).setdefault(scene, {})[name] = a


def fmt(v):
    return "–" if v is None or v != v else f"{v:.3f}"


def mean(xs):
    xs = [x for x in xs if x is not None and x == x]
    return sum(xs) / len(xs) if xs else None


order = {"spin4": 0, "frontier30": 1, "frontier100": 2}
for (kind, noisy) in sorted(runs, key=lambda k: (k[1], order.get(k[0], 9), k[0])):
    scenes = runs[(kind, noisy)]
    names = sorted({n for s in scenes.values() for n in s})
    print(f"\n### {kind}, {'noisy' if noisy else 'clean'} depth\n")
    head = ["scene", "points+"] + [f"AUROC {n}" for n in names] + ["AUROC unknown", "AUROC sparsity"]
    head += [f"AP {n}" for n in names] + ["AP unknown", "AP sparsity"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    cols = {}
    for scene in sorted(scenes, key=lambda s: (not s.startswith("proc"), s)):
        r = scenes[scene]
        base = next(iter(r.values()))
        ap = lambda a, k: a.get("average_precision", {}).get(k)
        row = [scene, f"{base['positives']}/{base['positives'] + base['negatives']}"]
        row += [fmt(r[n]["delta_net"]) if n in r else "–" for n in names]
        row += [fmt(base["unknown_neighbourhood"]), fmt(base["sparsity"])]
        row += [fmt(ap(r[n], "delta_net")) if n in r else "–" for n in names]
        row += [fmt(ap(base, "unknown_neighbourhood")), fmt(ap(base, "sparsity"))]
        print("| " + " | ".join(row) + " |")
        if scene.startswith("proc"):
            for i, v in enumerate(row[2:]):
                cols.setdefault(i, []).append(None if v == "–" else float(v))
    if cols:
        means = [mean(cols[i]) for i in range(len(cols))]
        n = len(names)
        print("| **mean, procedural** | | " + " | ".join(f"**{fmt(m)}**" for m in means) + " |")
        unk, spa = means[n], means[n + 1]
        if unk is not None and spa is not None:
            best = max(unk, spa)
            bar = max(0.85, best + min(0.10, (1 - best) / 2))
            print(f"\nBar for the procedural mean (issue 13): {bar:.3f} "
                  f"(better non-learned {best:.3f}).")
