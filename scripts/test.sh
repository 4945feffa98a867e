#!/usr/bin/env bash
# The project's test command (README.md): every unit, integration and end-to-end test.
# Builds the binaries first: the end-to-end tests start them as separate processes.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo build --locked -p uav-sim -p uav-drone -p uav-ground
cargo test --workspace --locked "$@"
# MAVLink conformance against pymavlink (installs its own Python environment).
scripts/conformance.sh
