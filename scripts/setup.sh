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
want=$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)

if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV with $($PYTHON --version)"
  "$PYTHON" -m venv "$VENV"
fi
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
  exit 0
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
echo "[setup] installing torch==2.13.0 (CPU build)"
"${PIP[@]}" install -c constraints.txt torch==2.13.0
echo "[setup] installing pgpose and its dependencies"
"${PIP[@]}" install -c constraints.txt -e ".[dev,mesh]"
echo "$want" > "$STAMP"
echo "[setup] done: $("$VENV/bin/python" -c 'import torch, cv2; print("torch", torch.__version__, "opencv", cv2.__version__)')"
