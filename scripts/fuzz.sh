#!/usr/bin/env bash
# Runs the loaders' fuzz targets (fuzz/, cargo-fuzz + libFuzzer) for
# SECONDS each (default 300), starting from the committed seeds in
# fuzz/seeds/<target>/:
#
#   scripts/fuzz.sh [SECONDS]                  # the log parsers: fuzz_pcd fuzz_mcap
#   TARGETS="fuzz_ply fuzz_gltf fuzz_obj" scripts/fuzz.sh 60
#
# Installs cargo-fuzz into ~/.cargo/bin when it is missing. `-s none`
# (coverage instrumentation, no sanitizer) builds on the stable toolchain;
# the first build compiles scage and its dependencies again, instrumented.
# A crash leaves its input in fuzz/artifacts/<target>/ and fails the
# script; reproduce it with `cargo fuzz run -s none <target> <file>` and
# keep it as a regression test beside the loader's tests.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-300}"
targets="${TARGETS:-fuzz_pcd fuzz_mcap}"
if ! cargo fuzz --version >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked
fi
for t in $targets; do
  mkdir -p "fuzz/corpus/$t"
  # -max_len: a bag seed is ~10 kB, over libFuzzer's default cap of 4 kB.
  cargo fuzz run -s none --release "$t" "fuzz/corpus/$t" "fuzz/seeds/$t" -- \
    -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=4096 -print_final_stats=1
done
