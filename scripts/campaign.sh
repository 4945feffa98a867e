#!/usr/bin/env bash
# Worlds nobody tuned for (issue 33): generated plants and arenas (and, with --shared, the shared
# worlds) flown in the lockstep host and judged against the outcomes each world expects; one table
# and a summary line, in the dev profile (optimized, as the demo and the tests). Arguments go to the
# campaign binary (--worlds N --seeds K --jobs J --sites plant,arena --first-world S --shared
# --sizes known|default --limit-s S --save DIR --min-success PCT).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo build --locked -p uav-e2e --bin campaign
exec "$CARGO_TARGET_DIR/debug/campaign" "$@"
