#!/usr/bin/env bash
# Conformance against independent peers. MAVLink: uav-sim against pymavlink (the reference Python MAVLink
# implementation) and MAVSDK-Python (mavsdk-grpc with its bundled mavsdk_server), which must fly it as
# it flies PX4 SITL. Occupancy map: our .bt files against OctoMap's own reader and labels. Markers: the
# detector against OpenCV's. Recordings: our MCAP files against the Python mcap readers. Installs
# its own Python environment (PyPI) and OctoMap (Debian) when missing, then runs pytest.
# Needs the uav-sim binary built (scripts/test.sh builds it first).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
python=$(scripts/venv.sh)
# OctoMap itself, for the occupancy map's .bt files and labels (installs liboctomap-dev if missing).
OCTOMAP_REF=$(scripts/octomap-ref.sh)
export OCTOMAP_REF
UAV_SIM="$CARGO_TARGET_DIR/debug/uav-sim" UAV_DRONE="$CARGO_TARGET_DIR/debug/uav-drone" UAV_GROUND="$CARGO_TARGET_DIR/debug/uav-ground" \
  "$python" -m pytest -q tests/conformance "$@"
