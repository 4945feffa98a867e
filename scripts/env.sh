# Shared settings for the project's scripts (sourced, not run).
# Builds are heavy (zenoh, rerun): keep one target directory outside the clone so CI and later runs
# reuse it.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/uav-inspection/target}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"
