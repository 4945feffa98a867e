#!/usr/bin/env bash
# Conformance against independent peers. MAVLink: uav-sim against pymavlink (the reference Python MAVLink
# implementation) and MAVSDK-Python (mavsdk-grpc with its bundled mavsdk_server), which must fly it as
# it flies PX4 SITL. Occupancy map: our .bt files against OctoMap's own reader and labels. Markers: the
# detector against OpenCV's. Recordings: our MCAP files against the Python mcap readers. The
# inspection report: in Chromium. The secure default: attacked by eclipse-zenoh (Python) during a demo. Installs its own Python environment (PyPI), OctoMap and Chromium
# (Debian) when missing, then runs pytest.
# Needs the uav-sim binary built (scripts/test.sh builds it first).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
python=$(scripts/venv.sh)
# OctoMap itself, for the occupancy map's .bt files and labels (installs liboctomap-dev if missing).
OCTOMAP_REF=$(scripts/octomap-ref.sh)
export OCTOMAP_REF
# A real browser for the inspection report (installs Debian's chromium if missing).
CHROMIUM=$(scripts/chromium.sh)
export CHROMIUM
# The independent ROS 2 peer (ros2-client on Zenoh), outside the workspace: its Zenoh features differ.
# Built in the workspace's target directory all the same: the half of its crates whose versions,
# features and profile match the workspace's are reused (after the workspace: 208 of 429 to build, 2 min).
cargo build --locked --quiet --manifest-path tests/ros2-peer/Cargo.toml --target-dir "$CARGO_TARGET_DIR"
export UAV_ROS2_PEER="$CARGO_TARGET_DIR/debug/uav-ros2-peer"
# Screenshots and PDFs the tests keep, outside the clone.
export UAV_ARTIFACTS="${UAV_ARTIFACTS:-$CARGO_TARGET_DIR/test-artifacts}"
UAV_SIM="$CARGO_TARGET_DIR/debug/uav-sim" UAV_DRONE="$CARGO_TARGET_DIR/debug/uav-drone" UAV_GROUND="$CARGO_TARGET_DIR/debug/uav-ground" \
  "$python" -m pytest -q tests/conformance "$@"
