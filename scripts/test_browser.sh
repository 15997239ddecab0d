#!/usr/bin/env bash
# Test set-up only (scripts/test.sh runs it; the demo never does): headless Chromium, Debian's
# package, for test/test_report.py, which opens the HTML report in a browser. Installed only
# when missing, only as root or with password-less sudo, without recommended packages (a
# headless browser needs none of them), apt's output to a log file and one line here. Where it
# cannot be installed, one line says how, and test/test_report.py fails saying the same.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then
  exit 0
fi
HOW="run 'sudo apt-get install -y --no-install-recommends chromium' (Debian 12), or put a chromium on PATH"
if ! command -v apt-get >/dev/null 2>&1; then
  echo "test set-up: chromium is missing and this machine has no apt-get: $HOW;" \
    "test/test_report.py fails without it" >&2
  exit 0
fi
if [ "$(id -u)" -eq 0 ]; then
  AS_ROOT=()
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
  AS_ROOT=(sudo -n)
else
  echo "test set-up: chromium is missing and this user cannot install it (not root, no" \
    "password-less sudo): $HOW; test/test_report.py fails without it" >&2
  exit 0
fi
LOG="$ROOT/.venv/chromium-install.log"
mkdir -p "$(dirname "$LOG")"
if { "${AS_ROOT[@]}" apt-get update \
  && "${AS_ROOT[@]}" env DEBIAN_FRONTEND=noninteractive \
    apt-get install -y --no-install-recommends chromium; } >"$LOG" 2>&1 \
  && command -v chromium >/dev/null 2>&1; then
  echo "test set-up: installed Debian's chromium ($(command -v chromium)) for" \
    "test/test_report.py; apt's output is in $LOG"
else
  echo "test set-up: installing chromium failed (apt's output is in $LOG);" \
    "test/test_report.py fails without it" >&2
fi
