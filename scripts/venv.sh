#!/usr/bin/env bash
# The project's Python environment (PyPI: the conformance peers, OpenCV, the MCAP readers), created
# and brought up to tests/conformance/requirements.txt when needed. Prints its python's path.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${UAV_CACHE:-$HOME/.cache/uav-inspection}/venv"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv" >&2
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r tests/conformance/requirements.txt >&2
echo "$venv/bin/python"
