"""Reload: a new artifact is loaded beside the old one and swapped; a bad one is refused, the old keeps serving;
requests running during a reload all succeed, each answered by one generation.

    pytest tests/service/test_reload.py
"""

from __future__ import annotations

import asyncio
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from dme_client import AsyncDMEClient, DMEClient, ValidationError

from index_builder.artifact import verify_artifact
from index_builder.testing import LINEAR_LOADER
from service.testing import serve_in_subprocess

ADMIN_KEY = "admin-secret-123"

PTS = (np.random.default_rng(0).normal(scale=0.03, size=(200, 3))).astype(np.float32)


@pytest.fixture(scope="module")
def reload_server(artifacts: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    live = tmp_path_factory.mktemp("reload") / "live"
    shutil.copytree(artifacts["a"], live)
    # 120 requests at once with retries=0: shedding (DME_MAX_WAIT_MS) off, so any failure is the reload's
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_ADMIN_API_KEY": ADMIN_KEY, "DME_MAX_WAIT_MS": "0"}
    with serve_in_subprocess(live, env) as url:
        yield url, live


def test_reload_swaps_and_bad_artifacts_are_refused(reload_server, artifacts: dict[str, Path], tmp_path: Path) -> None:
    url, _ = reload_server
    va = verify_artifact(artifacts["a"])["artifact_version"]
    vb = verify_artifact(artifacts["b"])["artifact_version"]
    assert va != vb
    with DMEClient(url, admin_api_key=ADMIN_KEY, retries=0) as c:
        assert c.infer_part(PTS, "pull the handle").artifact_version == va
        out = c.reload(str(artifacts["b"]))
        assert (out.artifact_version, out.previous_version) == (vb, va)
        assert c.infer_part(PTS, "pull the handle").artifact_version == vb
        assert c.index().artifact_version == vb

        bad = tmp_path / "bad"
        shutil.copytree(artifacts["a"], bad)
        data = bytearray((bad / "index.faiss").read_bytes())
        data[-5] ^= 0xFF
        (bad / "index.faiss").write_bytes(bytes(data))
        with pytest.raises(ValidationError, match=r"index\.faiss: sha256 .* still serving " + vb):
            c.reload(str(bad))
        with pytest.raises(ValidationError, match="manifest missing"):
            (bad / "manifest.json").unlink()
            c.reload(str(bad))
        with pytest.raises(ValidationError, match="does not exist"):
            c.reload(str(tmp_path / "nowhere"))
        assert c.infer_part(PTS, "pull the handle").artifact_version == vb
        assert c.ready()
        assert 'dme_reloads_total{outcome="refused"} 3.0' in c.metrics()


def test_requests_during_reload_all_succeed(reload_server, artifacts: dict[str, Path]) -> None:
    url, _ = reload_server
    va = verify_artifact(artifacts["a"])["artifact_version"]
    vb = verify_artifact(artifacts["b"])["artifact_version"]

    async def scenario() -> list[str]:
        async with AsyncDMEClient(url, admin_api_key=ADMIN_KEY, retries=0) as c:
            await c.reload(str(artifacts["a"]))

            async def one(i: int) -> str:
                await asyncio.sleep(0.002 * i)
                return (await c.infer_part(PTS + 0.001 * i, "pull the handle", k=2)).artifact_version

            async def reloads() -> None:
                for path in (artifacts["b"], artifacts["a"], artifacts["b"]):
                    await asyncio.sleep(0.05)
                    await c.reload(str(path))

            results = await asyncio.gather(*(one(i) for i in range(120)), reloads())
            return [r for r in results if isinstance(r, str)]

    versions = asyncio.run(scenario())
    assert len(versions) == 120
    assert set(versions) <= {va, vb}
    assert versions[0] == va  # sent before the first reload
