#!/usr/bin/env bash
# Create .venv (once) and install the project. torch is pinned first so that no later step lets
# pip pick a newer (multi-GB CUDA) build. Argument: the extras to install, default "dev"
# (pytest, ruff, import-linter, Ray: what the tests need); "none" installs the package alone,
# which is all the main job (scripts/train.sh) needs.
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS=${1:-dev}
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --disable-pip-version-check torch==2.13.0
if [ "$EXTRAS" = none ]; then
  python -m pip install -q --disable-pip-version-check -e .
else
  python -m pip install -q --disable-pip-version-check -e ".[$EXTRAS]"
fi
