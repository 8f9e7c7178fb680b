#!/usr/bin/env bash
# A long episode on a map larger than one GPU binding (issue 11): proc:house,
# a 20 x 20 m house without a ceiling centred on the origin, explored for
# STEPS frames by each policy in POLICIES; prints the peak table sizes, the
# growths and the time. Each episode's outputs (metrics.json with `map`,
# map_growth.csv, topdown.png, ...) stay in OUT/<policy>.
#   SCAGE=target/release/scage STEPS=400 POLICIES="frontier scage" bash scripts/large_map.sh
set -euo pipefail
cd "$(dirname "$0")/.."
SCAGE=${SCAGE:-target/release/scage}
STEPS=${STEPS:-400}
POLICIES=${POLICIES:-frontier}
OUT=${OUT:-out/large_map}
mkdir -p "$OUT"
for P in $POLICIES; do
  # Chamfer only at the end: against 4M ground-truth samples it costs ~100 s
  # per evaluation on this scene (a k-d tree of the reconstruction queried
  # far from it; issue 12 makes it faster).
  "$SCAGE" explore --scene proc:house --policy "$P" --steps "$STEPS" --chamfer-every 100000 \
    --out "$OUT/$P" 2>"$OUT.$P.log" || {
    echo "$P: failed: $(tail -n 1 "$OUT.$P.log")"
    continue
  }
  python3 - "$OUT/$P" <<'PY'
import csv, json, sys
d = sys.argv[1]
m = json.load(open(f"{d}/metrics.json"))
s = m["map"]
growths = list(csv.DictReader(open(f"{d}/map_growth.csv")))
causes = {c: sum(g["cause"] == c for g in growths) for c in ("Load", "Overflow")}
longest = max((int(g["longest_probe"]) for g in growths), default=0)
print(f"{m['policy']}: {m['steps']} steps ({m['stop_reason']}), coverage {100 * m['coverage']:.1f} %, "
      f"{m['seconds']:.0f} s ({m['steps_per_s']:.2f} steps/s) | block slots {s['block_slots']} "
      f"({s['blocks_used']} used, {s['block_shards']} binding(s)), point slots {s['point_slots']} "
      f"({s['points_used']} used = P̃), {s['gpu_bytes'] / 2**20:.0f} MiB | growths: {causes['Load']} at load, "
      f"{causes['Overflow']} on overflow, longest probe at a growth {longest}")
PY
done
