"""Fixtures: a tiny artifact and real uvicorn processes serving it (stand-in linear model: fast)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from index_builder.testing import LINEAR_LOADER, build_tiny_artifact
from service.testing import REPO, serve_in_subprocess

if str(REPO / "clients") not in sys.path:  # the client distribution, when not pip-installed
    sys.path.insert(0, str(REPO / "clients"))

ADMIN_KEY = "admin-secret-123"


@pytest.fixture(scope="session")
def artifacts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("artifacts")
    a, b = root / "a", root / "b"
    build_tiny_artifact(a, seed=0)
    build_tiny_artifact(b, seed=1, model_seed=4)
    return {"a": a, "b": b, "root": root}


@pytest.fixture(scope="session")
def server(artifacts: dict[str, Path]) -> Iterator[str]:
    """Default settings, admin enabled, a tiny body limit for the 413 tests."""
    env = {
        "DME_MODEL_LOADER": LINEAR_LOADER,
        "DME_ADMIN_API_KEY": ADMIN_KEY,
        "DME_MAX_BODY_BYTES": str(2 * 1024 * 1024),
        "DME_MAX_POINTS": "100000",
        "DME_BATCH_MAX_DELAY_MS": "5",
    }
    with serve_in_subprocess(artifacts["a"], env, log_path=artifacts["root"] / "server.log") as url:
        yield url
