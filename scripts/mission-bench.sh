#!/usr/bin/env bash
# The mission figures of issue 8: the plant mission as real processes with the attention policy and
# with the naive one (explore first, inspect after), same seed, in the dev profile (optimized, as
# the demo). Extra arguments go to mission-bench (--world FILE, --speed X, --seed N, --out DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo build --locked -p uav-sim -p uav-drone -p uav-ground
cargo build --locked -p uav-e2e --bin mission-bench
exec "$CARGO_TARGET_DIR/debug/mission-bench" "$@"
