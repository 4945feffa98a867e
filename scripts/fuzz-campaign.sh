#!/usr/bin/env bash
# A fuzz campaign: every target of `uav-fuzz` (each decoder and each consumer of decoded data) under
# libFuzzer (cargo-fuzz, installed from crates.io when missing, on the machine's nightly toolchain),
# RUNS executions each (default 1,000,000), then a table of executions, seconds and executions per
# second. Corpora and crash inputs are kept outside the clone, under the target directory. Exits
# non-zero if any target crashed; the input that did is in the artifacts folder printed.
# FUZZ_MAX_SECONDS bounds each target's run (libFuzzer's -max_total_time; default: no bound), for
# targets slower than a million executions in reasonable time: the table shows how many they made.
#   [FUZZ_MAX_SECONDS=S] scripts/fuzz-campaign.sh [RUNS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
runs="${1:-1000000}"
shift || true
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz-campaign: libFuzzer needs a nightly toolchain (rustup toolchain list shows none)" >&2
  exit 2
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  cargo install --locked cargo-fuzz
fi
targets=("$@")
if [ "${#targets[@]}" = 0 ]; then
  mapfile -t targets < <(ls fuzz/fuzz_targets | sed 's/\.rs$//')
fi
work="$CARGO_TARGET_DIR/fuzz-campaign"
mkdir -p "$work/artifacts"
# No sanitizer (the project's code is safe Rust; ASan would only slow the runs), debug assertions on
# (integer overflow panics, as in tests).
fuzz=(cargo +nightly fuzz)
flags=(--fuzz-dir fuzz --sanitizer none --debug-assertions --features libfuzzer --target-dir "$CARGO_TARGET_DIR/fuzz")
"${fuzz[@]}" build "${flags[@]}"
# Corpora start from valid inputs (uav_fuzz::seeds, the repository's mission and world files), so
# the runs explore past the headers from the first execution.
cargo run --quiet -p uav-fuzz --example seed_corpora -- "$work/corpus"
mkdir -p "$work/corpus/parse_mission" "$work/corpus/read_world"
cp config/missions/*.toml "$work/corpus/parse_mission/"
cp config/worlds/*.json "$work/corpus/read_world/"
printf '%-32s %12s %9s %12s %6s %s\n' target executions seconds "execs/s" edges result
failed=0
for t in "${targets[@]}"; do
  mkdir -p "$work/corpus/$t"
  log="$work/$t.log"
  start=$(date +%s.%N)
  if "${fuzz[@]}" run "${flags[@]}" "$t" "$work/corpus/$t" -- -runs="$runs" -max_len=4096 \
    -artifact_prefix="$work/artifacts/$t-" -print_final_stats=1 -max_total_time="${FUZZ_MAX_SECONDS:-0}" \
    >"$log" 2>&1; then
    result=ok
  else
    result="CRASH (see $log)"
    failed=1
  fi
  seconds=$(echo "$(date +%s.%N) - $start" | bc)
  # (A target that did not build or start prints no figures: `|| true` keeps the table going.)
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)
  execs="${execs:-0}"
  # Coverage: the edges libFuzzer's final status line counts (`cov:`).
  edges=$(grep -o 'cov: [0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)
  printf '%-32s %12s %9.1f %12.0f %6s %s\n' "$t" "$execs" "$seconds" "$(echo "$execs / $seconds" | bc -l)" \
    "${edges:-?}" "$result"
done
exit "$failed"
