#!/usr/bin/env bash
# Serve the embedded default: build the artifact if it is missing or does not verify, then start the service.
#   bash scripts/serve_default.sh               # → http://0.0.0.0:8000 (DME_PORT, DME_HOST override)
#   bash scripts/serve_default.sh --build-only  # only make sure artifacts/default exists (used by the Dockerfile)
# Steps (each skipped when its output exists): the shipped checkpoint dme/weights/default (DME_DEFAULT_CHECKPOINT
# overrides it; a directory without model.safetensors is trained first with `dme train --dataset synthetic --fold all`)
# → `dme build-index` with the household world's demonstrations as the library and the synthetic world's training
# segments for the part ranking, the request scenes also cut into panel candidates (drawer fronts, doors) and their
# Difference-of-Normals radii widened in sparse views (don_spacings=3), the ranking with the support of overlapping
# candidates (overlap_support=1; docs/results.md,
# "Scene path") → artifacts/default (published atomically) → uvicorn
# with language fusion and the motion-intent term on (DME_LANG_FUSION=4, DME_FUSION_LANGUAGE=minilm,
# DME_MOTION_INTENT=4 unless set) and each trajectory fitted to the chosen part (DME_FIT_GRASP=1: a turn about the
# part's axis, its grasp lowered onto the part; docs/sim-eval.md). DME_DTW_MATRIX_MAX=0 builds
# without the library's DTW-MT matrix (no decode=mbr; a third of the build time, docs/benchmarks.md).
# Needs the environment of scripts/setup.sh (the venv in .venv, or a python with the project installed: $PYTHON).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-$( [ -x .venv/bin/python ] && echo .venv/bin/python || echo python )}
ART=${DME_ARTIFACT:-artifacts/default}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
CKPT=${DME_DEFAULT_CHECKPOINT:-$("$PY" -m dme.weights)}
log() { echo "serve_default: $*" >&2; }

verified() { "$PY" -c "import sys; from index_builder.artifact import verify_artifact; verify_artifact(sys.argv[1])" "$1" 2>/dev/null; }

if verified "$ART"; then
  log "artifact $ART verified"
else
  if [ ! -f "$CKPT/model.safetensors" ]; then
    log "training a default model on the synthetic dataset (fold all) → $CKPT"
    "$PY" -m dme.cli train --dataset synthetic --fold all --out "$CKPT"
  fi
  # the numba kernels (the service's grids, the build's DTW-MT) compile into numba's cache in a process of their
  # own, on the core the build's first, single-threaded steps leave idle (dme/utils/warm_kernels.py)
  "$PY" -m dme.utils.warm_kernels &
  WARM=$!
  log "building the index → $ART"
  "$PY" -m dme.cli build-index --checkpoint "$CKPT" --dataset household --segments-dataset synthetic \
    --scene-segmentation panels=true --scene-segmentation don_spacings=3 --ranking overlap_support=1 \
    --dtw-matrix-max "${DME_DTW_MATRIX_MAX:-5000}" --out "$ART"
  wait "$WARM" || log "kernel warm-up failed (the service compiles them itself)"
fi

if [ "${1:-}" = "--build-only" ]; then exit 0; fi
# the product's retrieval: language fusion (the sentence encoder) and the motion-intent term, weights and language chosen
# on the scene benchmark's val split and its rewordings (docs/results.md, "Language fusion");
# DME_LANG_FUSION=0 DME_MOTION_INTENT=0 serves the paper's retrieval
export DME_LANG_FUSION=${DME_LANG_FUSION:-4} DME_FUSION_LANGUAGE=${DME_FUSION_LANGUAGE:-minilm}
export DME_MOTION_INTENT=${DME_MOTION_INTENT:-4}
# the closed loop's val split chose it (docs/sim-eval.md); DME_FIT_GRASP=0 returns the library's trajectories as they are
export DME_FIT_GRASP=${DME_FIT_GRASP:-1}
log "starting the service on ${DME_HOST:-0.0.0.0}:${DME_PORT:-8000} (artifact $ART)"
exec "$PY" -m service --artifact "$ART" --host "${DME_HOST:-0.0.0.0}" --port "${DME_PORT:-8000}"
