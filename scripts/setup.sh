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
# uv installs the same pinned set as pip ten times faster (downloads in parallel). uv reads
# no pip configuration: pip's find-links and certificate variables are handed to it; where
# pip is configured to use another index, pip itself installs, as it does whenever uv is
# unavailable or fails. Bytecode is compiled at install, as pip does: where
# PYTHONDONTWRITEBYTECODE is set, every process would otherwise compile numpy, scipy and rclpy
# from source again at import.
UV_VERSION=0.13.15
pip_has_index() {
  [ -n "${PIP_INDEX_URL:-}${PIP_EXTRA_INDEX_URL:-}${PIP_NO_INDEX:-}" ] && return 0
  "$VENV/bin/python" -m pip config list 2>/dev/null | grep -v '^:env:' \
    | grep -qE '\.(index-url|extra-index-url|find-links|no-index)='
}
install_with_uv() {
  pip_has_index && return 1
  "$VENV/bin/python" -m pip install --quiet "uv==$UV_VERSION" >/dev/null 2>&1 || return 1
  local links=() link
  for link in ${PIP_FIND_LINKS:-}; do links+=(--find-links "$link"); done
  local uv=(env ${PIP_CERT:+SSL_CERT_FILE="${SSL_CERT_FILE:-$PIP_CERT}"} "$VENV/bin/uv" pip
    install --quiet --compile-bytecode --python "$VENV/bin/python" "${links[@]}")
  "${uv[@]}" -r "$ROOT/requirements-dev.txt" && "${uv[@]}" --no-deps -e "$ROOT"
}
install_with_pip() {
  "$VENV/bin/python" -m pip install --quiet --upgrade pip
  "$VENV/bin/python" -m pip install --quiet -r "$ROOT/requirements-dev.txt"
  "$VENV/bin/python" -m pip install --quiet --no-deps -e "$ROOT"
}
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
  if ! install_with_uv; then
    [ -x "$VENV/bin/uv" ] && echo "setup: uv could not install the requirements; pip installs them" >&2
    install_with_pip
  fi
  echo "$WANT" > "$STAMP"
fi
# Compile the numba kernels into their on-disk cache now (~20 s once after a clone; ~2 s to
# check after), not inside the first node or test that steps a twin.
"$VENV/bin/python" "$ROOT/scripts/warm_kernels.py"
