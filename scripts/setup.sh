#!/usr/bin/env bash
# Create .venv from nothing and install pgpose with its dev and mesh extras.
#
# torch==2.13.0 is installed first and pinned through constraints.txt for every later
# install, so that no dependency can pull a different (multi-GB CUDA) torch build.
# Re-running is cheap: the install is skipped while pyproject.toml and constraints.txt
# are unchanged.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=.venv
STAMP=$VENV/.pgpose-installed
# A usable interpreter: Python 3.10 or newer, with pip (a venv made where python3-venv was
# missing has no pip).
GOOD='import sys, pip; sys.exit(0 if sys.version_info >= (3, 10) else 1)'

if ! command -v "$PYTHON" >/dev/null 2>&1; then
  echo "[setup] error: '$PYTHON' not found; install Python 3.10+ or run: make PY=/path/to/python3.10 ..." >&2
  exit 2
fi
if ! "$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)'; then
  echo "[setup] error: pgpose needs Python 3.10 or newer; '$PYTHON' is $("$PYTHON" --version 2>&1)." >&2
  echo "[setup]        run with another interpreter: make PY=python3.11 demo" >&2
  exit 2
fi
if [ -e "$VENV" ] && ! "$VENV/bin/python" -c "$GOOD" >/dev/null 2>&1; then
  echo "[setup] $VENV is unusable (no interpreter, Python older than 3.10, or no pip): recreating it"
  rm -rf "$VENV"
fi
if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV with $($PYTHON --version 2>&1)"
  if ! "$PYTHON" -m venv "$VENV"; then
    rm -rf "$VENV"
    echo "[setup] error: '$PYTHON -m venv' failed; on Debian/Ubuntu install the python3-venv package" >&2
    exit 2
  fi
fi
hash_files() {  # sha256 of pyproject.toml, constraints.txt and the venv's interpreter version
  { cat pyproject.toml constraints.txt; "$VENV/bin/python" --version 2>&1; } |
    { if command -v sha256sum >/dev/null 2>&1; then sha256sum; else shasum -a 256; fi; } | cut -d' ' -f1
}
want=$(hash_files)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
  exit 0
fi
rm -f "$STAMP"
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
echo "[setup] installing torch==2.13.0 (CPU build)"
"${PIP[@]}" install -c constraints.txt torch==2.13.0
echo "[setup] installing pgpose and its dependencies"
"${PIP[@]}" install -c constraints.txt -e ".[dev,mesh]"
echo "[setup] done: $("$VENV/bin/python" -c 'import torch, cv2; print("torch", torch.__version__, "opencv", cv2.__version__)')"
echo "$want" > "$STAMP"  # last: an install that failed half-way is retried on the next run
