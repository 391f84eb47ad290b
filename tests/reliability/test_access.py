"""Access: API keys (constant-time comparison), admin off unless keyed, CORS off by default, a non-root Docker
image, and an artifact directory the service never writes into (served read-only by a real uvicorn).

    pytest tests/reliability/test_access.py
"""

from __future__ import annotations

import hashlib
import hmac
import os
import re
import shutil
import stat
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from checks import ADMIN_KEY, API_KEY
from fastapi.testclient import TestClient
from pydantic import ValidationError

from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.main import create_app
from service.testing import REPO, serve_in_subprocess

PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype("<f4")
RAW = {"Content-Type": "application/octet-stream"}
INFERENCE = [
    ("POST", "/v1/infer/part"),
    ("POST", "/v1/infer"),
    ("GET", "/v1/index"),
    ("GET", "/v1/trajectories/0"),
]


def client(artifact: Path, **kw: object) -> TestClient:
    return TestClient(create_app(Settings(artifact=str(artifact), model_loader=LINEAR_LOADER, **kw)))  # type: ignore[arg-type]


def call(c: TestClient | httpx.Client, method: str, path: str, headers: dict[str, str]) -> httpx.Response:
    params = {"instruction": "pull the handle"}
    return c.request(method, path, content=PTS.tobytes(), headers={**RAW, **headers}, params=params)


@pytest.fixture(scope="module")
def keyed(artifacts: dict[str, Path]) -> Iterator[TestClient]:
    with client(artifacts["a"], api_key=API_KEY, admin_api_key=ADMIN_KEY) as c:
        yield c


@pytest.mark.parametrize(("method", "path"), INFERENCE)
def test_inference_routes_need_the_key(keyed: TestClient, method: str, path: str) -> None:
    wrong = [
        {},
        {"X-API-Key": "wrong-key-123"},
        {"X-API-Key": API_KEY[:-1]},
        {"X-API-Key": API_KEY + "x"},
        {"Authorization": "Bearer wrong-key-123"},
        {"X-API-Key": ""},
        {"X-API-Key": ADMIN_KEY},  # the admin key is not an inference key
    ]
    for headers in wrong:
        r = call(keyed, method, path, headers)
        assert r.status_code == 401, (headers, r.text)
        assert "API key" in r.json()["detail"] and r.headers["www-authenticate"] == "ApiKey"
    assert call(keyed, method, path, {"X-API-Key": API_KEY}).status_code == 200
    assert call(keyed, method, path, {"Authorization": f"Bearer {API_KEY}"}).status_code == 200


def test_admin_needs_the_admin_key(keyed: TestClient, artifacts: dict[str, Path]) -> None:
    body = {"artifact": str(artifacts["a"])}
    for headers in ({}, {"X-API-Key": API_KEY}, {"X-API-Key": "wrong-admin-key"}, {"X-API-Key": ADMIN_KEY[:-1]}):
        r = keyed.post("/v1/admin/reload", json=body, headers=headers)
        assert r.status_code == 401 and "admin API key" in r.json()["detail"], r.text
    assert keyed.post("/v1/admin/reload", json=body, headers={"X-API-Key": ADMIN_KEY}).status_code == 200


def test_health_needs_no_key(keyed: TestClient) -> None:
    assert keyed.get("/healthz").status_code == 200
    assert keyed.get("/readyz").json()["ready"] is True


def test_keys_are_compared_in_constant_time(keyed: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every key check goes through hmac.compare_digest, also for a key of the wrong length (no early exit)."""
    seen: list[tuple[bytes, bytes]] = []
    real = hmac.compare_digest

    def spy(a: bytes, b: bytes) -> bool:
        seen.append((a, b))
        return real(a, b)

    monkeypatch.setattr(hmac, "compare_digest", spy)
    for given in ("x", "wrong-key-123", API_KEY):
        call(keyed, "GET", "/v1/index", {"X-API-Key": given})
    assert seen == [(b"x", API_KEY.encode()), (b"wrong-key-123", API_KEY.encode()), (API_KEY.encode(),) * 2]
    keyed.post("/v1/admin/reload", headers={"X-API-Key": "nope"})
    assert seen[-1] == (b"nope", ADMIN_KEY.encode())
    deps = (REPO / "service" / "api" / "deps.py").read_text()
    assert "hmac.compare_digest" in deps and not re.search(r"==\s*(expected|settings\.\w*key)", deps)


def test_admin_is_disabled_unless_a_key_is_set(artifacts: dict[str, Path]) -> None:
    with client(artifacts["a"]) as c:
        for headers in ({}, {"X-API-Key": ADMIN_KEY}, {"X-API-Key": "anything-at-all"}):
            r = c.post("/v1/admin/reload", headers=headers)
            assert r.status_code == 403, r.text
            assert "disabled" in r.json()["detail"] and "DME_ADMIN_API_KEY" in r.json()["detail"]
        assert call(c, "POST", "/v1/infer/part", {}).status_code == 200  # no inference key configured: open


def test_cors_is_off_by_default(artifacts: dict[str, Path]) -> None:
    origin = {"Origin": "https://evil.example"}
    with client(artifacts["a"]) as c:
        r = call(c, "POST", "/v1/infer/part", origin)
        assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
        pre = c.options(
            "/v1/infer/part", headers={**origin, "Access-Control-Request-Method": "POST"}
        )  # a preflight is not answered with CORS headers either
        assert "access-control-allow-origin" not in pre.headers and pre.status_code in (405, 404, 400)
    with client(artifacts["a"], cors_origins=["https://app.example"]) as c:  # when configured: only that origin
        assert (
            call(c, "GET", "/healthz", {"Origin": "https://app.example"}).headers["access-control-allow-origin"]
            == "https://app.example"
        )
        assert "access-control-allow-origin" not in call(c, "GET", "/healthz", origin).headers


def test_unsafe_settings_are_refused() -> None:
    with pytest.raises(ValidationError, match="at least 8 characters"):
        Settings(api_key="short")
    with pytest.raises(ValidationError, match="at least 8 characters"):
        Settings(admin_api_key="1234567")
    with pytest.raises(ValidationError, match="wildcard origin is refused in production"):
        Settings(environment="production", cors_origins=["*"])


def test_dockerfile_runs_as_non_root() -> None:
    text = (REPO / "Dockerfile").read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    users = [ln.split(None, 1)[1] for ln in lines if ln.upper().startswith("USER ")]
    assert users and users[-1] not in ("root", "0", "0:0"), users
    last_user = max(i for i, ln in enumerate(lines) if ln.upper().startswith("USER "))
    assert not any(ln.upper().startswith("RUN ") for ln in lines[last_user:])  # nothing runs as root after USER
    assert re.search(r"useradd .*--uid \d+", text)  # a fixed, unprivileged uid
    assert any(ln.upper().startswith("HEALTHCHECK") for ln in lines)
    assert "DME_ARTIFACT=" in text and not re.search(r"^\s*VOLUME", text, re.M)


def tree_state(root: Path) -> dict[str, tuple[int, int, str]]:
    """Every entry under ``root``: (mode, mtime_ns, sha256 of files)."""
    out = {}
    for p in sorted([root, *root.rglob("*")]):
        st = p.lstat()
        digest = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
        out[str(p.relative_to(root))] = (st.st_mode, st.st_mtime_ns, digest)
    return out


@pytest.fixture()
def read_only_artifact(artifacts: dict[str, Path], tmp_path: Path) -> Iterator[Path]:
    ro = tmp_path / "ro"
    shutil.copytree(artifacts["a"], ro)
    for p in [*ro.rglob("*"), ro]:
        os.chmod(p, 0o555 if p.is_dir() else 0o444)
    yield ro
    for p in [ro, *ro.rglob("*")]:
        os.chmod(p, 0o755 if p.is_dir() else 0o644)


def test_a_read_only_artifact_is_served_and_never_written(read_only_artifact: Path) -> None:
    """chmod a-w on the artifact (as a read-only mount would be); the real service starts, serves, reloads it,
    and afterwards every entry is byte-, mode- and mtime-identical (that proof holds even when tests run as root,
    for whom chmod does not block writes)."""
    before = tree_state(read_only_artifact)
    assert all(not (mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)) for mode, _, _ in before.values())
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_API_KEY": API_KEY, "DME_ADMIN_API_KEY": ADMIN_KEY}
    with serve_in_subprocess(read_only_artifact, env) as url, httpx.Client(base_url=url, timeout=30) as c:
        assert c.get("/readyz").json()["ready"] is True
        for method, path in INFERENCE:
            assert call(c, method, path, {"X-API-Key": API_KEY}).status_code == 200
        assert c.post("/v1/admin/reload", headers={"X-API-Key": ADMIN_KEY}).status_code == 200
        assert call(c, "POST", "/v1/infer/part", {"X-API-Key": API_KEY}).status_code == 200
        assert call(c, "POST", "/v1/infer/part", {}).status_code == 401
    assert tree_state(read_only_artifact) == before
