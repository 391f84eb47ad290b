#!/usr/bin/env bash
# The README's main job on the embedded default (no data to download, no GPU); sets itself up:
#   synthetic data + the shipped DME model → FAISS index artifact (only if missing) → the REST service.
#   bash scripts/main.sh            # serves http://0.0.0.0:8000 (DME_HOST / DME_PORT override)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export DME_CACHE_DIR=${DME_CACHE_DIR:-$PWD/.cache/dme}
exec bash scripts/serve_default.sh "$@"
