#!/usr/bin/env bash
# Set up if needed (.venv, and the report test's browser: scripts/test_browser.sh), then run
# the whole test suite (what CI runs).
# With no arguments: the tests that start no ROS 2 process on both cores at once (pytest-xdist,
# a file per worker so module fixtures run once), then the live ones (marked in
# test/conftest.py) alone, so a live 1 kHz run never shares the machine with another test.
# With arguments: one pytest run of exactly those, e.g. `bash scripts/test.sh test/test_cli.py`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
bash "$ROOT/scripts/test_browser.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
if [ "$#" -gt 0 ]; then
  exec python -m pytest -q "$@"
fi
WORKERS="${VIB_TWIN_TEST_WORKERS:-$(nproc)}"
status=0
python -m pytest -q -m "not live" -n "$WORKERS" --dist loadfile --durations=15 || status=$?
python -m pytest -q -m live --durations=15 || status=$?
exit "$status"
