#!/usr/bin/env bash
# The mission figures of issue 8: the plant mission as real processes with the attention policy and
# with the naive one (explore first, inspect after), same seed. Release build. Extra arguments go to
# mission-bench (--world FILE, --speed X, --seed N, --out DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo build --release --locked -p uav-sim -p uav-drone -p uav-ground
cargo build --release --locked -p uav-e2e --bin mission-bench
exec "$CARGO_TARGET_DIR/release/mission-bench" "$@"
