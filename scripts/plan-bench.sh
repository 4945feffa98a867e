#!/usr/bin/env bash
# Our planner against OMPL's RRTstar (Debian's libompl-dev, installed if missing) on the plant's
# standard problems, same validity model, same run.   scripts/plan-bench.sh [SEEDS]   (default 10)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
if [ ! -f /usr/include/ompl-1.5/ompl/geometric/planners/rrt/RRTstar.h ]; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo apt-get install -y -q libompl-dev >/dev/null 2>&1 \
    || { $sudo apt-get update -q >/dev/null && $sudo apt-get install -y -q libompl-dev >/dev/null; }
fi
ref="${UAV_CACHE:-$HOME/.cache/uav-inspection}/ompl_ref"
src=tests/ompl/ompl_ref.cpp
if [ ! -x "$ref" ] || [ "$src" -nt "$ref" ]; then
  g++ -O2 -std=c++17 -I/usr/include/ompl-1.5 -I/usr/include/eigen3 -o "$ref" "$src" -lompl
fi
cargo build --release --locked -p uav-e2e --bin plan-bench
"$CARGO_TARGET_DIR/release/plan-bench" --seeds "${1:-10}" --ompl "$ref"
