#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite, slow tests included. Extra arguments go to
# pytest, e.g. `bash scripts/test.sh -m "not slow"` for the fast subset.
set -euo pipefail
# a relative data or cache folder means the one named where the command was given
for var in CROWDNAV_DATA_DIR CROWDNAV_CACHE_DIR; do
  if [ -n "${!var:-}" ] && [ "${!var#/}" = "${!var}" ]; then export "$var=$PWD/${!var}"; fi
done
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
ruff check .
lint-imports --no-cache
mkdocs build --strict --quiet --site-dir "$(mktemp -d)"  # the reference site: a broken reference fails
python -m pytest "$@"
