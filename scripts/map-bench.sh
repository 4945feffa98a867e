#!/usr/bin/env bash
# The occupancy-map benchmark against OctoMap on the identical plant scans, in one run: throughput,
# per-frame time, memory, lookups, label agreement, and callgrind instructions per point.
#   scripts/map-bench.sh [FRAMES]     (default 200)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
ref=$(scripts/octomap-ref.sh)
cargo build --release --locked -p uav-e2e --bin map-bench
"$CARGO_TARGET_DIR/release/map-bench" --frames "${1:-200}" --res 0.1 --res 0.05 --octomap "$ref" --callgrind
