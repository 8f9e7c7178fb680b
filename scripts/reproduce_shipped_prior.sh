#!/usr/bin/env bash
# Trains the shipped default prior (assets/delta_net_fast_shift.bpk) again
# from its documented command, with the build that made it, and checks that
# the result is the same model: the same tensors byte for byte and the same
# 120 logged losses as docs/bench/prior_steps12000_seed0_train.log.
#
#   usage: scripts/reproduce_shipped_prior.sh [WORK_DIR]   (default out/reproduce_prior)
#
# Why a fixed commit: a later change to the map pipeline or the trainer may
# move the training data or the rounding (as eafbd99 did to the previous
# default, docs/benchmarks.md, "Which change moved the training data"); the
# build at be80bed is the one that trained the shipped file (built from
# the working tree just before that commit, with the same sources). Its
# run also had --data-cache, --out and --snapshot-every 1000 (the
# sidecar's recipe), none of which changes the tensors (tests/training.rs
# checks the snapshots).
#
# Cost on the 2-core machine: a build of be80bed (a few minutes beside an
# existing target directory, about 17 min cold; set CARGO_TARGET_DIR to
# share one), 2 min of map making and 12000 steps of training: about 37 min
# alone on an AMD EPYC with AVX-512, about 83-118 min on an AVX2 one. The
# training is the README's command and resumes like it (run again with the
# same WORK_DIR). Verified on 2026-12-24 on the AMD EPYC with AVX-512
# that trained the file: tensors and the 120 losses equal (45 min, partly
# beside a CI run, with the training maps made again in its own cache).
# Burn's CPU kernels pick their SIMD path by CPU, and the same build and
# command trained other tensors on an AVX2 EPYC (docs/benchmarks.md, "How
# many steps"), so expect this check to pass only on a CPU with the same
# SIMD features.
#
# Burn writes a random id per parameter into the file's header, so the
# header differs on every run; the check compares what follows it (the
# tensors), after checking both headers have the same length.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
commit=be80bed
work="${1:-out/reproduce_prior}"
mkdir -p "$work"
work="$(cd "$work" && pwd)"
tree="$work/scage-$commit"
shipped="$repo/assets/delta_net_fast_shift.bpk"
shipped_log="$repo/docs/bench/prior_steps12000_seed0_train.log"

if [ ! -d "$tree" ]; then
  git -C "$repo" worktree add --detach "$tree" "$commit" >&2
fi
echo "reproduce_shipped_prior: building $commit in $tree" >&2
(cd "$tree" && cargo build --release --locked >&2)
bin="${CARGO_TARGET_DIR:-$tree/target}/release/scage"
# A shared target directory holds one scage binary: keep this one apart.
cp "$bin" "$work/scage-$commit.bin"

echo "reproduce_shipped_prior: training (log: $work/train.log)" >&2
"$work/scage-$commit.bin" train --preset fast --steps 12000 --batch 4 --scenes 24 --seed 0 \
  --nn-backend flex --data observed --target shift \
  --data-cache "$work/train_cache" --out "$work/fast_shift" 2>"$work/train.log"

trained="$work/fast_shift/delta_net.bpk"
# Burnpack: 4 magic bytes, 2 version bytes, a little-endian u32 header length.
header_end() { echo $((10 + $(od -An -tu4 -j6 -N4 "$1" | tr -d ' '))); }
fail=0
if [ "$(header_end "$shipped")" != "$(header_end "$trained")" ] ||
  [ "$(stat -c%s "$shipped")" != "$(stat -c%s "$trained")" ]; then
  echo "reproduce_shipped_prior: $trained and $shipped differ in size or header length" >&2
  fail=1
elif ! cmp -s -i "$(header_end "$shipped")" "$shipped" "$trained"; then
  echo "reproduce_shipped_prior: the tensors of $trained differ from $shipped" >&2
  fail=1
else
  echo "reproduce_shipped_prior: tensors equal to $shipped" >&2
fi
losses() { grep -o 'step [0-9]*/12000, mean loss of the last 100 steps [0-9.]*' "$1"; }
if diff <(losses "$shipped_log") <(losses "$work/train.log") >/dev/null; then
  echo "reproduce_shipped_prior: the $(losses "$shipped_log" | wc -l) logged losses equal $shipped_log" >&2
else
  echo "reproduce_shipped_prior: logged losses differ from $shipped_log" >&2
  fail=1
fi
exit "$fail"
