# DME inference service image: CPU-only torch, the embedded-default artifact built in, non-root, health-checked.
#   bash scripts/docker_smoke.sh                                   # CI: build, run, talk to it with the client
#   docker build -t dme-service . && docker run -p 8000:8000 dme-service
# The CPU torch wheel is taken from .cache/docker-wheels/ in the build context when present (docker_smoke.sh puts
# it there: pip inside `docker build` would otherwise fetch the multi-GB CUDA build from PyPI); without it the
# PyTorch CPU index is tried. artifacts/default is used when present in the context, else built here by
# scripts/serve_default.sh --build-only from the shipped checkpoint dme/weights/default (no training).
ARG BASE=python:3.11-slim
FROM ${BASE}

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    DEBIAN_FRONTEND=noninteractive OMP_NUM_THREADS=1

# Open3D's shared-library needs (libEGL: imported by open3d 0.19+ even headless)
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends libusb-1.0-0 libgl1 libegl1 libgomp1 >/dev/null \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app

# torch 2.13.0 CPU first, so the project's torch==2.13.0 requirement is already met
COPY pyproject.toml .cache/docker-wheel[s] /tmp/wheels/
RUN set -e; \
    if ls /tmp/wheels/torch-2.13.0*.whl >/dev/null 2>&1; then pip install -q /tmp/wheels/torch-2.13.0*.whl; \
    else pip install -q torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu; fi; \
    rm -rf /tmp/wheels

# dependencies with the service extra (cached while pyproject.toml is unchanged), then the code
COPY pyproject.toml README.md ./
COPY clients/pyproject.toml clients/README.md ./clients/
# open3d → open3d-cpu (same module and API, no CUDA kernels: libOpen3D 768 MB → a fraction of it)
RUN python -c "import re, tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
deps = p['dependencies'] + p['optional-dependencies']['service']; \
print('\n'.join(re.sub(r'^open3d(?![-\w])', 'open3d-cpu', d) for d in deps))" > /tmp/requirements.txt \
 && pip install -q -r /tmp/requirements.txt && rm /tmp/requirements.txt
COPY dme ./dme
COPY index_builder ./index_builder
COPY service ./service
COPY clients/dme_client ./clients/dme_client
RUN pip install -q --no-deps . ./clients

COPY scripts ./scripts
# optional context paths (the bracket patterns match nothing when they are absent; pyproject.toml keeps COPY valid)
COPY pyproject.toml artifact[s] /tmp/ctx-artifacts/
RUN set -e; mkdir -p artifacts; \
    if [ -d /tmp/ctx-artifacts/default ]; then mv /tmp/ctx-artifacts/default artifacts/default; fi; \
    rm -rf /tmp/ctx-artifacts; \
    bash scripts/serve_default.sh --build-only; \
    useradd --system --uid 10001 --no-create-home --home-dir /app dme; \
    chmod -R a+rX,go-w /app/artifacts  # root-owned: the service user can read, never write, the artifact

USER dme
# language fusion, the motion-intent term and the grasp fit as scripts/serve_default.sh serves them (docs/results.md,
# "Language fusion"; docs/sim-eval.md); DME_LANG_FUSION=0 DME_MOTION_INTENT=0 DME_FIT_GRASP=0 = the paper's answers
ENV DME_ARTIFACT=/app/artifacts/default DME_HOST=0.0.0.0 DME_PORT=8000 NUMBA_CACHE_DIR=/tmp/numba-cache \
    DME_LANG_FUSION=4 DME_FUSION_LANGUAGE=minilm DME_MOTION_INTENT=4 DME_FIT_GRASP=1
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 \
  CMD python -c "import urllib.request,sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status == 200 else 1)"
CMD ["python", "-m", "service"]
