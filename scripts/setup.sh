#!/usr/bin/env bash
# Create (or refresh) the repo's .venv with everything vib_twin needs, from PyPI alone.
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
# Headless Chromium (Debian's package) for test/test_report.py, which opens the HTML report
# in a browser. Installed only when missing, and only as root or with password-less sudo;
# otherwise say how, and that test will fail saying the same.
if ! command -v chromium >/dev/null 2>&1; then
  APT_INSTALL=(apt-get install -y -qq chromium)
  if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive "${APT_INSTALL[@]}" \
      || echo "setup: installing chromium failed; test/test_report.py will fail" >&2
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null && command -v apt-get >/dev/null 2>&1; then
    sudo -n apt-get update -qq && sudo -n DEBIAN_FRONTEND=noninteractive "${APT_INSTALL[@]}" \
      || echo "setup: installing chromium failed; test/test_report.py will fail" >&2
  else
    echo "setup: chromium is not installed and this user cannot install it (not root, no" \
      "password-less sudo): run 'sudo apt-get install -y chromium' (Debian 12), or" \
      "test/test_report.py will fail" >&2
  fi
fi
