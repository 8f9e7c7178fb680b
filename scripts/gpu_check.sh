#!/usr/bin/env bash
# Every GPU figure in one bounded call, for whenever a hardware GPU is at hand:
# the adapter, `scage profile render|map|delta-net` on the shared real meshes
# (GPU kernel vs CPU twin, Δ-Net flex vs wgpu) and the README's main command,
# written as one JSON (default out/gpu_check.json) with each step's wall time.
#
#   usage: scripts/gpu_check.sh [out.json]
#
# Uses target/release/scage (or $SCAGE); builds it first when missing (the
# build is not part of the 5-minute budget of the checks). Each check has its
# own timeout, so one hang cannot eat the others' time; a failed or timed-out
# check is recorded as such and the rest still run.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/gpu_check.json}"
SCAGE="${SCAGE:-${CARGO_TARGET_DIR:-target}/release/scage}"
SHARED="${SHARED:-../shared/data/real}"
if [ ! -x "$SCAGE" ]; then
  echo "gpu_check: building $SCAGE" >&2
  cargo build --release --locked >&2 || { echo "gpu_check: build failed" >&2; exit 1; }
fi
mkdir -p "$(dirname "$OUT")"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

# Seconds (3 decimals) since a `date +%s%N` stamp.
seconds_since() { local ns=$(( $(date +%s%N) - $1 )); printf '%d.%03d' $((ns / 1000000000)) $(((ns / 1000000) % 1000)); }
# One line of text as a JSON string.
json_str() { tr '\n"\\' '  /' | sed 's/^/"/; s/$/"/'; }

# run NAME SECONDS ARGS...: runs scage, keeps its JSON stdout (or an error record).
entries=()
run() {
  local name="$1" limit="$2"; shift 2
  local t0 rc wall
  t0=$(date +%s%N)
  timeout "$limit" "$SCAGE" "$@" >"$WORK/$name.json" 2>"$WORK/$name.err"
  rc=$?
  wall=$(seconds_since "$t0")
  echo "gpu_check: $name rc=$rc ${wall}s" >&2
  if [ "$rc" = 0 ] && [ -s "$WORK/$name.json" ]; then
    entries+=("\"$name\": {\"wall_s\": $wall, \"result\": $(cat "$WORK/$name.json")}")
  else
    entries+=("\"$name\": {\"wall_s\": $wall, \"exit\": $rc, \"error\": $(tail -n 3 "$WORK/$name.err" | json_str)}")
  fi
}

entries+=("\"adapters\": $(timeout 30 "$SCAGE" adapters 2>&1 | json_str)")
VG="$SHARED/van_gogh_room/van-gogh-room.mesh.ply"
HALL="$(ls "$SHARED"/space_ship_hallway/*.glb 2>/dev/null | head -n 1)"
[ -f "$VG" ] || VG="proc:default"
run profile_render_van_gogh 45 profile render --scene "$VG"
[ -n "$HALL" ] && run profile_render_hallway 45 profile render --scene "$HALL" --up y
run profile_map_van_gogh 60 profile map --scene "$VG"
run profile_delta_net 90 profile delta-net --presets tiny,base --backends flex,wgpu
# The main command, timed; its metrics.json carries the stage split.
t0=$(date +%s%N)
timeout 120 "$SCAGE" explore --scene proc:default --out "$WORK/main" >/dev/null 2>"$WORK/main.err"
rc=$?
wall=$(seconds_since "$t0")
echo "gpu_check: main_command rc=$rc ${wall}s" >&2
if [ "$rc" = 0 ]; then
  entries+=("\"main_command\": {\"wall_s\": $wall, \"result\": $(cat "$WORK/main/metrics.json")}")
else
  entries+=("\"main_command\": {\"wall_s\": $wall, \"exit\": $rc, \"error\": $(tail -n 3 "$WORK/main.err" | json_str)}")
fi

{
  echo "{"
  echo "\"date\": \"$(date -u +%FT%TZ)\", \"host\": \"$(hostname)\", \"commit\": \"$(git rev-parse --short HEAD 2>/dev/null)\","
  (IFS=,; echo "${entries[*]}")
  echo "}"
} >"$OUT"
echo "gpu_check: wrote $OUT" >&2
