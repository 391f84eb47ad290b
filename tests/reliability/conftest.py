"""Fixtures for the reliability suite: tiny artifacts (stand-in linear model) built once per session.

pytest tests/reliability
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from index_builder.testing import build_tiny_artifact
from service.testing import REPO

if str(REPO / "clients") not in sys.path:  # the client distribution, when not pip-installed
    sys.path.insert(0, str(REPO / "clients"))


@pytest.fixture(scope="session")
def artifacts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two published artifacts with different versions (``a``, ``b``) and their parent directory (``root``)."""
    root = tmp_path_factory.mktemp("rel-artifacts")
    a, b = root / "a", root / "b"
    build_tiny_artifact(a, seed=0)
    build_tiny_artifact(b, seed=1, model_seed=4)
    return {"a": a, "b": b, "root": root}
