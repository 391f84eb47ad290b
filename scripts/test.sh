#!/usr/bin/env bash
# The test command of the README: sets up the environment, lints, runs the whole test suite.
#   bash scripts/test.sh            (extra arguments go to pytest, e.g. -k dtw)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export DME_CACHE_DIR=${DME_CACHE_DIR:-$PWD/.cache/dme}
# The real data pack must be present for the parity tests (../shared/data/robobarista-derived).
if [ -d ../shared/data/robobarista-derived ]; then export DME_REQUIRE_PACK=1; fi
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/python -m pytest "$@"
