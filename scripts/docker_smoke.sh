#!/usr/bin/env bash
# CI smoke test of the Docker image: build it, run it, talk to it with the Python client, stop it.
#   bash scripts/docker_smoke.sh          (needs root for the Docker set-up; ~5-10 min the first time)
# 1. ../shared/scripts/docker-local-base.sh: Docker engine + local base image (no registry on this network);
# 2. the default artifact is built on the host if missing (scripts/serve_default.sh --build-only) so the image
#    build only copies it; the CPU torch wheel is copied into .cache/docker-wheels/ (gitignored);
# 3. docker build --build-arg BASE=local/bookworm-python:latest; docker run -p PORT:8000;
# 4. wait for /readyz, then /v1/infer/part and /v1/infer through dme_client; stop the container.
set -euo pipefail
cd "$(dirname "$0")/.."
export DOCKER_BUILDKIT=0
IMAGE=${DME_IMAGE:-dme-service:smoke}
PORT=${DME_SMOKE_PORT:-18080}
PY=${PYTHON:-$( [ -x .venv/bin/python ] && echo .venv/bin/python || echo python3 )}
log() { echo "docker_smoke: $*" >&2; }

BASE=$(bash ../shared/scripts/docker-local-base.sh | tail -1)
log "base image $BASE"

bash scripts/serve_default.sh --build-only

mkdir -p .cache/docker-wheels
if ! ls .cache/docker-wheels/torch-2.13.0*cpu*.whl >/dev/null 2>&1; then
  WHEEL=$(ls /opt/wheels/torch-2.13.0*cpu*cp311*.whl ~/.cache/dme-wheels/torch-2.13.0*cpu*cp311*.whl 2>/dev/null | head -1 || true)
  if [ -z "$WHEEL" ]; then
    log "no local torch 2.13.0 CPU wheel; trying pip download"
    "$PY" -m pip download -q torch==2.13.0 --no-deps --only-binary=:all: --python-version 3.11 \
      --platform manylinux_2_28_x86_64 -d .cache/docker-wheels || true
  else
    cp "$WHEEL" .cache/docker-wheels/
  fi
fi
ls .cache/docker-wheels/ >&2 || true

log "building $IMAGE"
t0=$(date +%s)
docker build --build-arg BASE="$BASE" -t "$IMAGE" . >&2
log "built in $(( $(date +%s) - t0 )) s; size $(docker image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1/1e6}')"

CID=$(docker run -d -p "127.0.0.1:$PORT:8000" "$IMAGE")
cleanup() { docker logs --tail 30 "$CID" >&2 2>&1 || true; docker rm -f "$CID" >/dev/null 2>&1 || true; }
trap cleanup EXIT
log "container ${CID:0:12} on port $PORT"

PYTHONPATH="$PWD:$PWD/clients${PYTHONPATH:+:$PYTHONPATH}" "$PY" - "$PORT" <<'PY'
import sys, time
import numpy as np
from dme_client import DMEClient
from dme.data import load_dataset

url = f"http://127.0.0.1:{sys.argv[1]}"
with DMEClient(url, timeout=120) as c:
    t0 = time.time()
    c.wait_ready(timeout_s=300)
    print(f"docker_smoke: ready after {time.time() - t0:.1f} s; serving {c.index().artifact_version}", file=sys.stderr)
    ds = load_dataset("synthetic", n_objects=3)
    pair = next(p for p in ds.pairs if p.part is not None)
    r = c.infer_part(pair.part.points, pair.instruction.text or "pull", k=3)
    assert len(r.trajectories) == 3 and r.trajectories[0].score >= r.trajectories[1].score
    print(f"docker_smoke: /v1/infer/part ok: top id {r.best.id} score {r.best.score:.3f} "
          f"gap {r.confidence.gap:.3f} ({r.timings_ms['total']:.1f} ms)", file=sys.stderr)
    scene = ds.scenes[pair.object_id]
    s = c.infer(scene.points, pair.instruction.text or "pull", sensor_origin=scene.sensor_origin.tolist())
    step = s.steps[0]
    assert len(step.segment.point_indices) > 0 and len(step.trajectories) == 1
    print(f"docker_smoke: /v1/infer ok: segment of {len(step.segment.point_indices)} points, "
          f"trajectory {step.best.id} ({s.timings_ms['total']:.1f} ms)", file=sys.stderr)
    import httpx  # the viewer's page and vendored three.js are package data of the installed service
    ui = [httpx.get(f"{url}/ui/{f}", timeout=30) for f in ("", "viewer.js", "vendor/three/three.core.js")]
    assert all(r.status_code == 200 for r in ui) and "viewer.js" in ui[0].text, [r.status_code for r in ui]
    print("docker_smoke: /ui/ ok", file=sys.stderr)
PY
docker stop -t 10 "$CID" >/dev/null
log "ok"
