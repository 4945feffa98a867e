#!/usr/bin/env bash
# Debian's Chromium for the report's browser test (tests/conformance/test_report.py), installed
# when missing; prints the browser's path.
set -euo pipefail
if ! command -v chromium >/dev/null 2>&1; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo apt-get install -y -q chromium >/dev/null 2>&1 \
    || { $sudo apt-get update -q >/dev/null && $sudo apt-get install -y -q chromium >/dev/null; }
fi
command -v chromium
