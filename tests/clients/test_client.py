"""dme-client unit tests over a mock transport: encoding, retries, typed errors, result parsing, CLI.
(The client against a real server is exercised by every test in tests/service.)

    pytest tests/clients
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from dme_client import (
    AsyncDMEClient,
    DMEClient,
    DMEConnectionError,
    NotFoundError,
    PayloadTooLargeError,
    ServiceUnavailableError,
    encode_cloud,
)
from dme_client.cli import main as cli_main

REPO = Path(__file__).resolve().parents[2]

WP = [{"gripper": "open", "position": [0.1, 0.2, 0.3], "orientation": [0, 0, 0, 1]}] * 15
HIT = {
    "id": 4,
    "score": 0.9,
    "demo_id": "d1_1",
    "source": {"object_id": "obj00", "part_name": "part_1", "instruction": "pull"},
    "waypoints_part": WP,
    "waypoints_scene": WP,
}
PART = {
    "instruction": "pull",
    "trajectories": [HIT, {**HIT, "id": 5, "score": 0.5}],
    "confidence": {"top_score": 0.9, "gap": 0.4},
    "transform": np.eye(4).tolist(),
    "artifact_version": "v1",
    "timings_ms": {"total": 1.0},
}


def test_encode_cloud_formats(tmp_path: Path) -> None:
    pts = np.arange(12, dtype=np.float64).reshape(4, 3)
    body, ctype = encode_cloud(pts)
    assert ctype == "application/octet-stream"
    np.testing.assert_array_equal(np.frombuffer(body, "<f4").reshape(4, 3), pts)
    (tmp_path / "a.ply").write_bytes(b"ply...")
    assert encode_cloud(tmp_path / "a.ply") == (b"ply...", "model/ply")
    assert encode_cloud(b"xyz", "npy")[1] == "application/x-npy"
    with pytest.raises(ValueError, match="shape"):
        encode_cloud(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="unknown extension"):
        encode_cloud(tmp_path / "a.stl")
    with pytest.raises(ValueError, match="need format"):
        encode_cloud(b"123")


def test_request_shape_and_typed_result() -> None:
    seen: list[httpx.Request] = []

    def handler(req: httpx.Request) -> httpx.Response:
        seen.append(req)
        return httpx.Response(200, json=PART)

    with DMEClient("http://x", transport=httpx.MockTransport(handler), api_key="k-123456789") as c:
        r = c.infer_part(np.zeros((2, 3)), "pull", k=2, frame=np.eye(4))
    req = seen[0]
    assert req.url.path == "/v1/infer/part"
    assert req.headers["content-type"] == "application/octet-stream"
    assert req.headers["x-api-key"] == "k-123456789"
    assert req.url.params["instruction"] == "pull" and req.url.params["k"] == "2"
    assert len(req.url.params["frame"].split(",")) == 16
    assert len(req.content) == 2 * 3 * 4
    assert r.best.id == 4 and r.confidence.gap == 0.4
    assert r.best.waypoints_part.positions.shape == (15, 3)
    assert r.transform.shape == (4, 4)


def test_manual_steps_are_repeated_params() -> None:
    seen: list[httpx.Request] = []
    step = {k: v for k, v in PART.items() if k not in ("artifact_version", "timings_ms", "instruction")}
    seg = {"point_indices": [1, 2], "n_points": 2, "bbox_min": [0, 0, 0], "bbox_max": [1, 1, 1],
           "frame": np.eye(4).tolist(), "score": 0.7}  # fmt: skip
    doc = {"steps": [{**step, "instruction": s, "segment": seg} for s in ("a b", "c d")], "artifact_version": "v",
           "timings_ms": {}}  # fmt: skip

    def handler(req: httpx.Request) -> httpx.Response:
        seen.append(req)
        return httpx.Response(200, json=doc)

    with DMEClient("http://x", transport=httpx.MockTransport(handler)) as c:
        r = c.infer(np.zeros((2, 3)), ["a b", "c d"], sensor_origin=[0, -1, 1])
    assert seen[0].url.params.get_list("step") == ["a b", "c d"]
    assert "instruction" not in seen[0].url.params
    assert seen[0].url.params["sensor_origin"] == "0.0,-1.0,1.0"
    assert [s.instruction for s in r.steps] == ["a b", "c d"]
    np.testing.assert_array_equal(r.steps[1].segment.point_indices, [1, 2])


def test_retries_on_503_and_connection_errors_then_succeeds() -> None:
    calls = {"n": 0}

    def handler(req: httpx.Request) -> httpx.Response:
        calls["n"] += 1
        if calls["n"] == 1:
            raise httpx.ConnectError("refused", request=req)
        if calls["n"] == 2:
            return httpx.Response(503, json={"detail": "loading"})
        return httpx.Response(200, json=PART)

    with DMEClient("http://x", transport=httpx.MockTransport(handler), retries=3, backoff_s=0.001) as c:
        assert c.infer_part(np.zeros((2, 3)), "pull").best.id == 4
    assert calls["n"] == 3


def test_gives_up_after_retries() -> None:
    def down(req: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("refused", request=req)

    c = DMEClient("http://x", transport=httpx.MockTransport(down), retries=2, backoff_s=0.001)
    with c, pytest.raises(DMEConnectionError, match="refused"):
        c.index()
    busy = httpx.MockTransport(lambda req: httpx.Response(503, json={"detail": "not loaded yet"}))
    with DMEClient("http://x", transport=busy, retries=1, backoff_s=0.001) as c:
        with pytest.raises(ServiceUnavailableError, match="not loaded yet") as e:
            c.index()
        assert e.value.status == 503


@pytest.mark.parametrize(("status", "cls"), [(404, NotFoundError), (413, PayloadTooLargeError)])
def test_error_status_maps_to_typed_exception_without_retry(status: int, cls: type) -> None:
    calls = {"n": 0}

    def handler(req: httpx.Request) -> httpx.Response:
        calls["n"] += 1
        return httpx.Response(status, json={"detail": "server says what to fix"})

    c = DMEClient("http://x", transport=httpx.MockTransport(handler), retries=3)
    with c, pytest.raises(cls, match="server says what to fix") as e:
        c.trajectory(1)
    assert e.value.message == "server says what to fix" and calls["n"] == 1


def test_async_client_retries_and_parses() -> None:
    calls = {"n": 0}

    async def handler(req: httpx.Request) -> httpx.Response:
        calls["n"] += 1
        return httpx.Response(503 if calls["n"] == 1 else 200, json=PART)

    async def run() -> int:
        async with AsyncDMEClient("http://x", transport=httpx.MockTransport(handler), backoff_s=0.001) as c:
            return (await c.infer_part(np.zeros((2, 3)), "pull")).best.id

    assert asyncio.run(run()) == 4 and calls["n"] == 2


def test_cli_prints_json_and_reports_errors(monkeypatch, tmp_path: Path, capsys) -> None:
    np.save(tmp_path / "part.npy", np.zeros((3, 3), np.float32))
    orig = DMEClient.__init__

    def init(self, base_url="http://x", transport=None, **kw):  # type: ignore[no-untyped-def]
        orig(self, base_url, transport=httpx.MockTransport(lambda r: httpx.Response(200, json=PART)), **kw)

    monkeypatch.setattr(DMEClient, "__init__", init)
    assert cli_main(["infer-part", str(tmp_path / "part.npy"), "pull the handle", "--k", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["trajectories"][0]["id"] == 4

    sent: list[httpx.Request] = []

    def init_seen(self, base_url="http://x", transport=None, **kw):  # type: ignore[no-untyped-def]
        t = httpx.MockTransport(lambda r: sent.append(r) or httpx.Response(200, json=PART))
        orig(self, base_url, transport=t, **kw)

    monkeypatch.setattr(DMEClient, "__init__", init_seen)
    assert cli_main(["infer-part", str(tmp_path / "part.npy"), "pull", "--lang-fusion", "2"]) == 0
    assert sent[-1].url.params["lang_fusion"] == "2.0"
    capsys.readouterr()

    def init_err(self, base_url="http://x", transport=None, **kw):  # type: ignore[no-untyped-def]
        t = httpx.MockTransport(lambda r: httpx.Response(422, json={"detail": "instruction is empty"}))
        orig(self, base_url, transport=t, **kw)

    monkeypatch.setattr(DMEClient, "__init__", init_err)
    assert cli_main(["infer", str(tmp_path / "part.npy"), " "]) == 1
    assert "instruction is empty" in capsys.readouterr().err


def test_client_imports_neither_torch_nor_open3d() -> None:
    code = (
        "import sys, dme_client, dme_client.cli; print(sorted({'torch', 'open3d', 'faiss', 'dme'} & set(sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO / "clients"
    ).stdout
    assert out.strip() == "[]"


def test_cli_output_into_a_closed_pipe_is_not_an_error(tmp_path: Path) -> None:
    """``dme-client ... | head -c 10``: no traceback, exit 0 (a mock server answers with a large JSON body)."""
    code = (
        "import httpx, sys\n"
        "from dme_client import cli, client\n"
        "doc = {'artifact_version': 'v', 'format_version': 1, 'created_utc': None, 'path': 'p', 'counts': {},\n"
        "       'index': {}, 'dataset': {'pad': 'x' * 1_000_000}, 'packages': {}, 'segments': False}\n"
        "orig = client.DMEClient.__init__\n"
        "def init(self, base_url, transport=None, **kw):\n"
        "    orig(self, base_url, transport=httpx.MockTransport(lambda r: httpx.Response(200, json=doc)), **kw)\n"
        "client.DMEClient.__init__ = init\n"
        "cli.DMEClient = client.DMEClient\n"
        "sys.exit(cli.main(['index']))\n"
    )
    cmd = f'{sys.executable} -c "$CODE" | head -c 10 >/dev/null; exit ${{PIPESTATUS[0]}}'
    env = {"CODE": code, "PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO / "clients")}
    r = subprocess.run(["bash", "-c", cmd], env=env, capture_output=True, text=True, timeout=60)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.returncode == 0
