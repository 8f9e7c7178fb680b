#!/usr/bin/env bash
# A long episode on a map larger than one GPU binding (issue 11): proc:house,
# a 20 x 20 m house without a ceiling centred on the origin, explored for
# STEPS frames by each policy in POLICIES, then mapped from a grid of poses
# that sees all of it; prints the peak table sizes, the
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

# The whole house seen: 784 frames from a 14 x 14 grid of positions 1.5 m
# apart at 1.2 m, four yaws each, pitched alternately up 20° and down 10°
# (`scage map`). Its block table outgrows one 128 MiB binding on llvmpipe.
read -r -a POSES <<<"$(python3 -c "
print(' '.join(f'--pose={-9.75 + 1.5 * i:.2f},{-9.75 + 1.5 * j:.2f},1.2,{yaw},{20 if (i + j) % 2 else -10}'
               for i in range(14) for j in range(14) for yaw in (0, 90, 180, 270)))")"
"$SCAGE" map --scene proc:house "${POSES[@]}" --out "$OUT/whole_house" 2>"$OUT.whole_house.log"
python3 - "$OUT/whole_house" <<'PY'
import json, sys
m = json.load(open(f"{sys.argv[1]}/metrics.json"))
s = m["map"]
print(f"whole house: {m['frames']} frames, coverage {100 * m['coverage']:.1f} % | block slots {s['block_slots']} "
      f"({s['blocks_used']} used, {s['block_shards']} binding(s)), point slots {s['point_slots']} "
      f"({s['points_used']} used = P̃), {s['gpu_bytes'] / 2**20:.0f} MiB")
PY
