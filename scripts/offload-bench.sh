#!/usr/bin/env bash
# Issue 10's planning figures: the same plan requests onboard (the drone's budget) and on a ground
# planner (its larger budget) over a real Zenoh link on loopback, in one run.
#   scripts/offload-bench.sh [--seeds N] [--budget-ms MS] [--frames N]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo build --release --locked -p uav-e2e --bin offload-bench
exec "$CARGO_TARGET_DIR/release/offload-bench" "$@"
