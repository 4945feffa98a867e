#!/usr/bin/env bash
# Our marker detector against OpenCV's ArucoDetector (opencv-python-headless from the project's venv,
# one thread, default parameters and with sub-pixel refinement) on the same rendered frames, same run.
#   scripts/aruco-bench.sh [IMAGES] [DIR]   (default 320 frames in out/aruco-bench)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
python=$(scripts/venv.sh)
dir="${2:-out/aruco-bench}"
cargo build --release --locked -p uav-e2e --bin aruco-bench
"$CARGO_TARGET_DIR/release/aruco-bench" --images "${1:-320}" --dir "$dir"
"$python" scripts/aruco_bench.py "$dir"
