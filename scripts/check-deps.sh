#!/usr/bin/env bash
# Checks the dependency rules of ARCHITECTURE.md with `cargo tree`:
#  - uav-autonomy does no I/O: no network, async runtime, MAVLink or viewer crate, not even uav-protocol;
#  - uav-wire (the wire contract) has no network, async runtime or CLI: a crate that only needs the
#    messages does not build Zenoh;
#  - uav-drone never depends on rerun;
#  - the ground (uav-ground) and what it shares with the drone (uav-planning) do not depend on the
#    onboard process (uav-drone), the flight-controller link (uav-fc) nor MAVLink;
#  - only uav-fc knows NED: no other crate defines an ENU/NED conversion.
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
deps_of() { cargo tree --locked -e normal -p "$1" --prefix none --format '{p}' | awk '{print $1}' | sort -u; }

autonomy=$(deps_of uav-autonomy)
for banned in zenoh tokio mavlink rerun mcap uav-protocol uav-fc; do
  if grep -qx "$banned" <<<"$autonomy"; then echo "rule broken: uav-autonomy depends on $banned"; fail=1; fi
done
wire=$(deps_of uav-wire)
for banned in zenoh tokio clap mavlink rerun uav-protocol; do
  if grep -qx "$banned" <<<"$wire"; then echo "rule broken: uav-wire depends on $banned"; fail=1; fi
done
if grep -qx rerun <<<"$(deps_of uav-drone)"; then echo "rule broken: uav-drone depends on rerun"; fail=1; fi
for crate in uav-ground uav-planning; do
  crate_deps=$(deps_of $crate)
  for banned in uav-drone uav-fc mavlink; do
    if grep -qx "$banned" <<<"$crate_deps"; then echo "rule broken: $crate depends on $banned"; fail=1; fi
  done
done
for crate in uav-protocol uav-autonomy uav-fc uav-planning; do
  if grep -qx rerun <<<"$(deps_of $crate)"; then echo "rule broken: $crate depends on rerun"; fail=1; fi
done
# ENU/NED conversions: functions with a `ned` or `frd` word in their name, outside drone/fc.
if grep -rnE 'fn ([a-z0-9]+_)*(ned|frd)(_[a-z0-9]+)*\(' --include='*.rs' wire protocol drone/autonomy drone/sim drone/node ground tests; then
  echo "rule broken: ENU/NED conversions belong in uav-fc (drone/fc/src/frames.rs)"; fail=1
fi
if [ "$fail" = 0 ]; then echo "dependency rules hold"; fi
exit "$fail"
