"""Load shedding: beyond ``DME_MAX_QUEUE`` inference requests in flight on a worker (``DME_MAX_SCENE_QUEUE``
for scenes), a request is refused at once with 429 and ``Retry-After``; the admitted ones are still served.

Requests are held in flight deterministically by sending their bodies slowly (a request counts from its head,
before its body is read).

    pytest tests/service/test_shedding.py
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlparse

import httpx
import numpy as np
import pytest

from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.testing import serve_in_subprocess

PART = np.random.default_rng(0).random((200, 3), dtype=np.float32) * 0.1


@pytest.fixture(scope="module")
def url(artifacts: dict[str, Path]) -> Iterator[str]:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_MAX_QUEUE": "2", "DME_MAX_SCENE_QUEUE": "1"}
    env["DME_RETRY_AFTER_S"] = "3"
    with serve_in_subprocess(artifacts["a"], env, log_path=artifacts["root"] / "shed-server.log") as u:
        yield u


def hold(url: str, path: str) -> tuple[socket.socket, bytes]:
    """A raw-float32 request to ``path`` whose body is sent all but its last bytes: it stays in flight."""
    u = urlparse(url)
    body = PART.astype("<f4").tobytes()
    s = socket.create_connection((u.hostname, u.port), timeout=10)
    head = (
        f"POST {path}?instruction=pull%20the%20handle HTTP/1.1\r\nHost: x\r\n"
        f"Content-Type: application/octet-stream\r\nContent-Length: {len(body)}\r\n\r\n"
    ).encode()
    s.sendall(head + body[:-8])
    return s, body[-8:]


def finish(s: socket.socket, rest: bytes) -> bytes:
    s.sendall(rest)
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += s.recv(65536)
    s.close()
    return buf.split(b"\r\n", 1)[0]


def post_part(url: str) -> httpx.Response:
    body = {"points": PART.tolist(), "instruction": "pull the handle"}
    return httpx.post(url + "/v1/infer/part", json=body, timeout=30)


def wait_until_full(url: str) -> None:
    """Until the held requests have reached the app (a further request is shed)."""
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        r = post_part(url)
        if r.status_code == 429:
            return
        assert r.status_code == 200, r.text
        time.sleep(0.05)
    raise AssertionError("the held requests never filled the queue")


def test_default_limits_follow_the_batcher_and_the_segmentation_pool() -> None:
    assert Settings(batch_max_size=16, segmentation_workers=3).queue_limits() == (32, 12)
    assert Settings(max_queue=5, max_scene_queue=9).queue_limits() == (5, 5)  # scenes are inference requests too


def test_full_queue_answers_429_with_retry_after_and_admitted_requests_finish(url: str) -> None:
    held = [hold(url, "/v1/infer/part") for _ in range(2)]
    wait_until_full(url)
    r = post_part(url)
    assert r.status_code == 429 and r.headers["retry-after"] == "3", (r.status_code, r.headers)
    assert "DME_MAX_QUEUE=2" in r.json()["detail"]
    for s, rest in held:
        assert b" 200 " in finish(s, rest)
    assert post_part(url).status_code == 200  # room again
    metrics = httpx.get(url + "/metrics").text
    shed = [ln for ln in metrics.splitlines() if ln.startswith('dme_shed_total{route="part"}')]
    assert shed and float(shed[0].split()[-1]) >= 1, shed


def test_scene_limit_leaves_room_for_parts(url: str) -> None:
    held = hold(url, "/v1/infer")
    deadline = time.monotonic() + 10
    while True:  # the held scene request reached the app once a second scene is shed
        r = httpx.post(url + "/v1/infer", json={"points": PART.tolist(), "instruction": "open it"}, timeout=30)
        if r.status_code == 429:
            break
        assert time.monotonic() < deadline, r.text
        time.sleep(0.05)
    assert "DME_MAX_SCENE_QUEUE=1" in r.json()["detail"]
    assert post_part(url).status_code == 200  # one of two slots is taken, parts still get in
    held[0].close()
