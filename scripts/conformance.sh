#!/usr/bin/env bash
# MAVLink conformance of uav-sim against independent peers: pymavlink (the reference Python MAVLink
# implementation) and MAVSDK-Python (mavsdk-grpc with its bundled mavsdk_server), which must fly it as
# it flies PX4 SITL. Installs its own Python environment (PyPI) under the cache, then runs pytest.
# Needs the uav-sim binary built (scripts/test.sh builds it first).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
venv="${UAV_CACHE:-$HOME/.cache/uav-inspection}/venv"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r tests/conformance/requirements.txt
UAV_SIM="$CARGO_TARGET_DIR/debug/uav-sim" "$venv/bin/python" -m pytest -q tests/conformance "$@"
