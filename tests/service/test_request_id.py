"""Request ids: every answer carries ``X-Request-ID`` (the client's when it is a plain token, else a new one),
and every access/log line of the server names it.

    pytest tests/service/test_request_id.py
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import httpx
import numpy as np
from fastapi.testclient import TestClient

from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.main import create_app
from service.testing import serve_in_subprocess

PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype("<f4")


def test_every_answer_has_a_request_id(artifacts: dict[str, Path]) -> None:
    app = create_app(Settings(artifact=str(artifacts["a"]), model_loader=LINEAR_LOADER))
    with TestClient(app) as c:
        given = c.get("/healthz", headers={"X-Request-ID": "robot-7:req/42"})
        assert given.headers["x-request-id"] == "robot-7:req/42"
        ids = set()
        for method, path, kw in [
            ("GET", "/healthz", {}),
            ("GET", "/v1/trajectories/999999", {}),  # 404
            ("POST", "/v1/infer/part", {"json": {"points": [[0, 0, 0]]}}),  # 422 (no instruction)
            ("POST", "/v1/infer/part", {"content": PTS.tobytes(), "params": {"instruction": "pull the handle"},
                                         "headers": {"Content-Type": "application/octet-stream"}}),
            ("GET", "/nope", {}),
        ]:  # fmt: skip
            r = c.request(method, path, **kw)
            assert re.fullmatch(r"[0-9a-f]{32}", r.headers["x-request-id"]), (path, r.status_code, r.headers)
            ids.add(r.headers["x-request-id"])
        assert len(ids) == 5  # a new one each
        bad = c.get("/healthz", headers={"X-Request-ID": "x" * 200})  # too long: replaced, never echoed
        assert re.fullmatch(r"[0-9a-f]{32}", bad.headers["x-request-id"])
        assert c.get("/healthz", headers={"X-Request-ID": "a b"}).headers["x-request-id"] != "a b"


def test_unhandled_error_is_a_500_with_the_request_id(artifacts: dict[str, Path]) -> None:
    app = create_app(Settings(artifact=str(artifacts["a"]), model_loader=LINEAR_LOADER))

    @app.get("/boom")
    async def boom() -> None:
        raise RuntimeError("boom")

    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/boom", headers={"X-Request-ID": "boom-1"})
    assert r.status_code == 500 and r.headers["x-request-id"] == "boom-1"
    assert "X-Request-ID" in r.json()["detail"]


def test_access_and_log_lines_carry_the_request_id(artifacts: dict[str, Path]) -> None:
    log = artifacts["root"] / "request-id.log"
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_LOG_LEVEL": "info"}
    with serve_in_subprocess(artifacts["a"], env, log_path=log) as url:
        r = httpx.post(
            url + "/v1/infer/part",
            content=PTS.tobytes(),
            params={"instruction": "pull the handle"},
            headers={"Content-Type": "application/octet-stream", "X-Request-ID": "trace-abc-123"},
        )
        assert r.status_code == 200 and r.headers["x-request-id"] == "trace-abc-123"
        anon = httpx.get(url + "/v1/index").headers["x-request-id"]
        deadline = time.monotonic() + 5
        while "trace-abc-123" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
    lines = log.read_text().splitlines()
    access = [ln for ln in lines if " dme.access " in ln]
    assert any("[trace-abc-123]" in ln and "POST /v1/infer/part" in ln and " 200 " in ln for ln in access), access
    assert any(f"[{anon}]" in ln and "GET /v1/index" in ln for ln in access), access
    dme_lines = [ln for ln in lines if " dme." in ln]
    assert dme_lines and all(re.search(r" \[[^\]]+\] ", ln) for ln in dme_lines), dme_lines
