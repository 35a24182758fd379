#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite, slow tests included. Extra arguments go to
# pytest, e.g. `bash scripts/test.sh -m "not slow"` for the fast subset.
set -euo pipefail
. "$(dirname "$0")/absolute_data_dirs.sh"
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
ruff check .
lint-imports --no-cache
mkdocs build --strict --quiet --site-dir "$(mktemp -d)"  # the reference site: a broken reference fails
python -m pytest "$@"
