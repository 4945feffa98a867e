#!/usr/bin/env bash
# The main job: builds the three binaries, then runs `uav-ground demo`, which starts the simulator and
# the drone as separate processes on loopback (Zenoh peer mode, no router) and checks the whole path.
# Extra arguments go to `uav-ground demo` (try --help).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo build --locked -p uav-sim -p uav-drone -p uav-ground
exec "$CARGO_TARGET_DIR/debug/uav-ground" demo "$@"
