#!/usr/bin/env bash
# Builds the OctoMap reference (tests/octomap/octomap_ref.cpp) against Debian's liboctomap-dev,
# installing the library first if it is missing, and prints the binary's path. Used by the map
# benchmark and by the conformance test that reads our .bt files with OctoMap's own reader.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
if [ ! -f /usr/include/octomap/octomap.h ] || [ ! -f /usr/include/valgrind/callgrind.h ]; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo apt-get install -y -q liboctomap-dev valgrind >/dev/null 2>&1 \
    || { $sudo apt-get update -q >/dev/null && $sudo apt-get install -y -q liboctomap-dev valgrind >/dev/null; }
fi
out="${UAV_CACHE:-$HOME/.cache/uav-inspection}/octomap_ref"
src=tests/octomap/octomap_ref.cpp
if [ ! -x "$out" ] || [ "$src" -nt "$out" ]; then
  mkdir -p "$(dirname "$out")"
  g++ -O2 -std=c++17 -o "$out" "$src" -loctomap -loctomath
fi
echo "$out"
