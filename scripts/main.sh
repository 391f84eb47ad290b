#!/usr/bin/env bash
# The README's main job on the embedded default (no data to download, no GPU); sets itself up.
#   bash scripts/main.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export DME_CACHE_DIR=${DME_CACHE_DIR:-$PWD/.cache/dme}
exec .venv/bin/dme evaluate --dataset synthetic --method all-baselines --out runs/evaluate-synthetic
