#!/usr/bin/env bash
# The project's test command (README.md): every unit, integration and end-to-end test.
# Installs what the tests need (Python peers for conformance tests) into a venv outside the clone.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo test --workspace --locked "$@"
