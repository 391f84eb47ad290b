"""Artifact integrity: a flipped byte, a truncated file, a missing file, a wrong format version, a manifest
checksum mismatch (and more) are refused at start-up and at reload with a message naming the file.

At start-up the service is live but never half-ready: ``/healthz`` 200, ``/readyz`` 503 with the reason, every
``/v1`` route 503 — until a good artifact is reloaded. At reload the refused artifact leaves the old one serving.

    pytest tests/reliability/test_integrity.py
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from checks import ADMIN_KEY
from fastapi.testclient import TestClient

from index_builder.artifact import verify_artifact
from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.main import create_app
from service.testing import serve_in_subprocess

PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype("<f4")
RAW = {"Content-Type": "application/octet-stream"}
ADMIN = {"X-API-Key": ADMIN_KEY}


def flip(rel: str) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        data = bytearray((d / rel).read_bytes())
        data[len(data) // 2] ^= 0x01
        (d / rel).write_bytes(bytes(data))

    return damage


def truncate(rel: str) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        data = (d / rel).read_bytes()
        (d / rel).write_bytes(data[: len(data) // 2])

    return damage


def edit_manifest(fn: Callable[[dict], None]) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        m = json.loads((d / "manifest.json").read_text())
        fn(m)
        (d / "manifest.json").write_text(json.dumps(m))

    return damage


def garbage_with_matching_checksum(d: Path) -> None:
    """A file that passes its checksum but does not load (e.g. a builder bug): still refused."""
    (d / "index.faiss").write_bytes(b"not a faiss index" * 10)
    m = json.loads((d / "manifest.json").read_text())
    m["files"]["index.faiss"] = {"size": 170, "sha256": hashlib.sha256(b"not a faiss index" * 10).hexdigest()}
    (d / "manifest.json").write_text(json.dumps(m))


def _bad_sha(m: dict) -> None:
    m["files"]["library.json"]["sha256"] = "0" * 64


def _version(m: dict) -> None:
    m["format_version"] = 2


DAMAGES: dict[str, tuple[Callable[[Path], None], str]] = {
    "flipped-byte-index": (flip("index.faiss"), "index.faiss: sha256"),
    "flipped-byte-library": (flip("library.npz"), "library.npz: sha256"),
    "flipped-byte-model": (flip("model/linear_model.json"), "linear_model.json: sha256"),
    "truncated-library": (truncate("library.npz"), "library.npz: size"),
    "truncated-segments": (truncate("segments.npz"), "segments.npz: size"),
    "missing-index": (lambda d: (d / "index.faiss").unlink(), "index.faiss: file listed in the manifest is missing"),
    "missing-manifest": (lambda d: (d / "manifest.json").unlink(), "manifest.json: manifest missing"),
    "wrong-format-version": (edit_manifest(_version), "format version 2"),
    "manifest-checksum-mismatch": (edit_manifest(_bad_sha), "library.json: sha256"),
    "manifest-not-json": (lambda d: (d / "manifest.json").write_text("{trunc"), "manifest.json: unreadable manifest"),
    "extra-file": (lambda d: (d / "model" / "evil.pt").write_bytes(b"x"), "evil.pt: file not in the manifest"),
    "verified-but-unloadable": (garbage_with_matching_checksum, "failed to load"),
}


@pytest.fixture(scope="module")
def damaged(artifacts: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("damaged")
    out = {}
    for name, (damage, _) in DAMAGES.items():
        shutil.copytree(artifacts["a"], root / name)
        damage(root / name)
        out[name] = root / name
    return out


def check_not_ready(client: httpx.Client | TestClient, artifact: Path, needle: str) -> None:
    assert client.get("/healthz").status_code == 200  # live
    r = client.get("/readyz")
    assert r.status_code == 503 and r.json()["ready"] is False and r.json()["artifact_version"] is None
    assert needle in r.json()["detail"], r.json()["detail"]
    assert str(artifact.resolve()) in r.json()["detail"]  # names the artifact (and the file)
    for method, path in (("GET", "/v1/index"), ("GET", "/v1/trajectories/0"), ("POST", "/v1/infer/part")):
        r = client.request(method, path, content=PTS.tobytes(), headers=RAW, params={"instruction": "pull"})
        assert r.status_code == 503 and "not loaded" in r.json()["detail"], (path, r.text)


@pytest.mark.parametrize("name", list(DAMAGES))
def test_refused_at_start_up_and_never_half_ready(damaged: dict[str, Path], name: str) -> None:
    """In-process start-up (the app's real lifespan) for every damage; the real process below for one."""
    settings = Settings(artifact=str(damaged[name]), model_loader=LINEAR_LOADER)
    with TestClient(create_app(settings)) as client:
        check_not_ready(client, damaged[name], DAMAGES[name][1])


@pytest.fixture(scope="module")
def refused_server(damaged: dict[str, Path]) -> Iterator[str]:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_ADMIN_API_KEY": ADMIN_KEY}
    with serve_in_subprocess(damaged["flipped-byte-index"], env, wait_ready=False) as url:
        yield url


def test_a_real_process_starts_live_not_ready_until_a_good_reload(
    refused_server: str, damaged: dict[str, Path], artifacts: dict[str, Path]
) -> None:
    url = refused_server
    with httpx.Client(base_url=url, timeout=30) as c:
        check_not_ready(c, damaged["flipped-byte-index"], DAMAGES["flipped-byte-index"][1])
    r = httpx.post(url + "/v1/admin/reload", json={"artifact": str(artifacts["a"])}, headers=ADMIN, timeout=30)
    assert r.status_code == 200 and r.json()["previous_version"] is None
    assert httpx.get(url + "/readyz").json()["ready"] is True
    r = httpx.post(url + "/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "pull"})
    assert r.status_code == 200


@pytest.fixture(scope="module")
def healthy(artifacts: dict[str, Path]) -> Iterator[str]:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_ADMIN_API_KEY": ADMIN_KEY}
    with serve_in_subprocess(artifacts["a"], env) as url:
        yield url


@pytest.mark.parametrize("name", list(DAMAGES))
def test_refused_at_reload_and_the_old_keeps_serving(
    healthy: str, damaged: dict[str, Path], artifacts: dict[str, Path], name: str
) -> None:
    va = verify_artifact(artifacts["a"])["artifact_version"]
    r = httpx.post(healthy + "/v1/admin/reload", json={"artifact": str(damaged[name])}, headers=ADMIN, timeout=30)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert detail.startswith("artifact refused: ") and DAMAGES[name][1] in detail and f"still serving {va}" in detail
    assert httpx.get(healthy + "/readyz").json()["artifact_version"] == va
    r = httpx.post(healthy + "/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "pull"})
    assert r.status_code == 200 and r.json()["artifact_version"] == va
