#!/usr/bin/env bash
# Two scage binaries on the same episodes, alternating, in one run: steps/s
# (new ÷ old), the stage split and whether the episode results agree. The
# machines are shared and noisy, so only ratios measured this way mean much.
#
#   usage: scripts/side_by_side.sh OLD_BINARY NEW_BINARY [OUT_DIR] [EPISODE...]
#
# An EPISODE is "policy:scene[:steps]" (default: the README's main command,
# scage:proc:default, and frontier and nbvp on the same scene). Writes
# OUT_DIR/<label>/{old,new}/ (each `scage explore` output) and
# OUT_DIR/summary.md.
set -euo pipefail
OLD="$1"; NEW="$2"; OUT="${3:-out/side_by_side}"; shift 2; [ $# -gt 0 ] && shift
EPISODES=("$@")
[ ${#EPISODES[@]} -gt 0 ] || EPISODES=("scage:proc:default" "frontier:proc:default" "nbvp:proc:default")
mkdir -p "$OUT"
field() { # field FILE KEY...: a number from metrics.json
  python3 -c "import json,sys; d=json.load(open(sys.argv[1]))
for k in sys.argv[2:]: d=d[k]
print(d)" "$@"
}
{
  echo "| episode | binary | steps | steps/s | seconds | render | integrate | anomaly | views+gain+planning | metrics | coverage % | Chamfer ×10⁻³ |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
} >"$OUT/summary.md"
for ep in "${EPISODES[@]}"; do
  policy="${ep%%:*}"; rest="${ep#*:}"
  steps=""
  case "$rest" in proc:*:*) steps="${rest##*:}"; rest="${rest%:*}" ;; esac
  label="$(echo "$policy-$rest${steps:+-$steps}" | tr ':/=' '___')"
  for which in old new; do
    bin="$OLD"; [ "$which" = new ] && bin="$NEW"
    dir="$OUT/$label/$which"
    args=(explore --scene "$rest" --policy "$policy" --out "$dir")
    [ -n "$steps" ] && args+=(--steps "$steps")
    echo "side_by_side: $which $policy on $rest" >&2
    mkdir -p "$OUT/$label"
    "$bin" "${args[@]}" >/dev/null 2>"$dir.log" || { echo "side_by_side: $which failed, see $dir.log" >&2; exit 1; }
    m="$dir/metrics.json"
    t() { printf '%.1f' "$(field "$m" timing "$1")"; }
    plan=$(python3 -c "import json; t=json.load(open('$m'))['timing']; print('%.1f' % (t['views']+t['gain']+t['planning']))")
    printf '| %s | %s | %s | %.2f | %.1f | %s | %s | %s | %s | %s | %.2f | %.2f |\n' \
      "$policy on $rest" "$which" "$(field "$m" steps)" "$(field "$m" steps_per_s)" "$(field "$m" seconds)" \
      "$(t render)" "$(t integrate)" "$(t anomaly)" "$plan" "$(t metrics)" \
      "$(python3 -c "print(100*$(field "$m" coverage))")" "$(field "$m" surface chamfer_e3)" >>"$OUT/summary.md"
  done
  o="$OUT/$label/old/metrics.json"; n="$OUT/$label/new/metrics.json"
  ratio=$(python3 -c "import json; a=json.load(open('$o')); b=json.load(open('$n')); print('%.2f' % (b['steps_per_s']/a['steps_per_s']))")
  same="differs"
  if cmp -s "$OUT/$label/old/reconstruction.ply" "$OUT/$label/new/reconstruction.ply"; then same="identical"; fi
  echo "| $policy on $rest | **new ÷ old** | | **$ratio×** | | | | | | | P̃ $same | |" >>"$OUT/summary.md"
done
cat "$OUT/summary.md"
