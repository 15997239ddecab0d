#!/usr/bin/env bash
# Create (or refresh) the repo's .venv with everything vib_twin needs, from PyPI alone; it
# installs nothing outside .venv (the report test's browser is scripts/test_browser.sh's).
# Idempotent: re-runs only pip when requirements changed since the last setup.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "setup: the ROS 2 Jazzy wheels need CPython 3.11; $PYTHON is $("$PYTHON" --version)" >&2
  exit 1
fi
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
STAMP="$VENV/.vib_twin_requirements"
WANT="$(cat "$ROOT/requirements.txt" "$ROOT/requirements-dev.txt" "$ROOT/setup.py" | sha256sum)"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
  "$VENV/bin/python" -m pip install --quiet --upgrade pip
  "$VENV/bin/python" -m pip install --quiet -r "$ROOT/requirements-dev.txt"
  "$VENV/bin/python" -m pip install --quiet --no-deps -e "$ROOT"
  echo "$WANT" > "$STAMP"
fi
# Compile the numba kernels into their on-disk cache now (~20 s once after a clone; ~2 s to
# check after), not inside the first node or test that steps a twin.
"$VENV/bin/python" "$ROOT/scripts/warm_kernels.py"
