"""``dme serve`` connection limits through a real uvicorn process: a connection that never sends a whole request
head is closed after ``DME_HEADER_TIMEOUT_S`` (408 when part of one arrived); slow-but-complete heads, slow
bodies (the body has its own timeout) and keep-alive reuse still work.

    pytest tests/service/test_server.py
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.server import GRACEFUL_SHUTDOWN_S, uvicorn_options
from service.testing import serve_in_subprocess

HEADER_S = 1.0


@pytest.fixture(scope="module")
def url(artifacts: dict[str, Path]) -> Iterator[str]:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_HEADER_TIMEOUT_S": str(HEADER_S), "DME_BODY_TIMEOUT_S": "5"}
    with serve_in_subprocess(artifacts["a"], env, log_path=artifacts["root"] / "cli-server.log") as u:
        yield u


def connect(url: str) -> socket.socket:
    u = urlparse(url)
    s = socket.create_connection((u.hostname, u.port), timeout=10)
    return s


def read_until_closed(s: socket.socket, limit_s: float = 8.0) -> tuple[bytes, float]:
    """Everything the server sends until it closes, and how long after the call that took."""
    t0, out = time.monotonic(), b""
    s.settimeout(limit_s)
    while True:
        try:
            chunk = s.recv(65536)
        except TimeoutError:
            raise AssertionError(f"connection still open after {limit_s} s; received {out!r}") from None
        if not chunk:
            return out, time.monotonic() - t0
        out += chunk


def read_response(s: socket.socket) -> bytes:
    """One whole response (head + Content-Length body) on a keep-alive connection."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += s.recv(65536)
    head, _, body = buf.partition(b"\r\n\r\n")
    length = next(
        int(v) for k, _, v in (ln.partition(b":") for ln in head.split(b"\r\n")) if k.lower() == b"content-length"
    )
    while len(body) < length:
        body += s.recv(65536)
    return head + b"\r\n\r\n" + body


def test_silent_connection_is_closed_after_the_header_timeout(url: str) -> None:
    with connect(url) as s:
        data, took = read_until_closed(s)
    assert data == b""  # nothing was asked: closed without an answer
    assert HEADER_S * 0.8 <= took < HEADER_S + 3.0


def test_partial_head_gets_408_and_is_closed(url: str) -> None:
    with connect(url) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ")  # slowloris: a head that never ends
        data, took = read_until_closed(s)
    assert data.startswith(b"HTTP/1.1 408 "), data
    assert b"request head not received within 1 s" in data
    assert took < HEADER_S + 3.0


def test_slow_head_within_the_limit_and_slow_body_are_served(url: str) -> None:
    with connect(url) as s:
        for part in (b"GET /healthz HTTP/1.1\r\n", b"Host: x\r\n", b"Connection: close\r\n\r\n"):
            s.sendall(part)
            time.sleep(HEADER_S / 4)
        data, _ = read_until_closed(s)
    assert data.startswith(b"HTTP/1.1 200 "), data
    # the head is complete at once, the body takes longer than the header timeout: only the body timeout applies
    pts = np.random.default_rng(0).normal(scale=0.03, size=(50, 3)).round(4).tolist()
    body = json.dumps({"points": pts, "instruction": "pull the handle"}).encode()
    head = b"POST /v1/infer/part HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nConnection: close\r\n"
    with connect(url) as s:
        s.sendall(head + b"Content-Length: %d\r\n\r\n" % len(body))
        third = len(body) // 3 + 1
        for i in range(0, len(body), third):
            time.sleep(HEADER_S / 2)
            s.sendall(body[i : i + third])
        data, _ = read_until_closed(s)
    assert data.startswith(b"HTTP/1.1 200 "), data[:300]
    assert b'"trajectories"' in data


def test_keep_alive_connection_gets_a_new_head_deadline(url: str) -> None:
    with connect(url) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        assert read_response(s).startswith(b"HTTP/1.1 200 ")
        time.sleep(HEADER_S * 1.5)  # longer than the header timeout, shorter than keep-alive (5 s): still open
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        assert read_response(s).startswith(b"HTTP/1.1 200 ")
        s.sendall(b"GET /healthz HTT")  # a stalled second head on the reused connection
        data, took = read_until_closed(s)
    assert data.startswith(b"HTTP/1.1 408 "), data
    assert took < HEADER_S + 3.0


def test_uvicorn_options_follow_the_settings() -> None:
    opts = uvicorn_options(Settings(header_timeout_s=2.5, port=8123))
    assert opts["http"].header_timeout_s == 2.5 and opts["port"] == 8123
    assert opts["timeout_graceful_shutdown"] == GRACEFUL_SHUTDOWN_S and opts["access_log"] is False


def test_oversized_request_head_is_refused(url: str) -> None:
    """h11's limit (uvicorn's default): a head still incomplete after 16 KiB → 400 at once (an endless header
    never waits for the head deadline)."""
    with connect(url) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 20_000)
        data, took = read_until_closed(s)
    assert data.startswith(b"HTTP/1.1 400 "), data[:200]
    assert took < HEADER_S  # refused at once, not by the head deadline


def test_whole_oversized_head_in_one_read_is_refused_too(url: str) -> None:
    """A complete head over 16 KiB sent at once is refused like an incomplete one (h11 alone parsed it when it
    arrived in one read); a 15 KiB head is served; a pipelined oversized head after a good request gets the good
    answer, then 400."""
    big = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 20_000 + b"\r\n\r\n"
    with connect(url) as s:
        s.sendall(big)
        data, _ = read_until_closed(s)
    assert data.startswith(b"HTTP/1.1 400 ") and b"larger than 16384 bytes" in data, data[:200]
    with connect(url) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 15_000 + b"\r\n\r\n")
        assert read_response(s).startswith(b"HTTP/1.1 200 ")
    with connect(url) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" + big)
        data, _ = read_until_closed(s)
    first, _, rest = data.partition(b'{"status":"ok"}')
    assert first.startswith(b"HTTP/1.1 200 ") and rest.startswith(b"HTTP/1.1 400 "), data[:400]


def test_head_size_limit_boundary() -> None:
    from service.server import MAX_HEAD_BYTES, head_too_large

    line = b"GET / HTTP/1.1\r\nX: "
    exact = line + b"a" * (MAX_HEAD_BYTES - len(line) - 4) + b"\r\n\r\n"
    assert len(exact) == MAX_HEAD_BYTES and not head_too_large(exact + b"body" * 10_000)
    assert head_too_large(line + b"a" * (MAX_HEAD_BYTES - len(line) - 3) + b"\r\n\r\n")
    assert not head_too_large(line + b"a" * 100)  # incomplete, still small
    assert head_too_large(line + b"a" * MAX_HEAD_BYTES)  # incomplete, already too large


def read_proc(pid: int, name: str) -> bytes:
    try:
        return Path(f"/proc/{pid}/{name}").read_bytes()
    except OSError:  # gone, or not ours
        return b""


def python_pids() -> list[int]:
    """Our ``python -m service`` processes."""
    return [
        int(p.name)
        for p in Path("/proc").iterdir()
        if p.name.isdigit() and b"-m\x00service" in read_proc(int(p.name), "cmdline")
    ]


def worker_pids(server_pid: int) -> list[int]:
    """uvicorn's worker processes: children of the supervisor that are Python (not the resource tracker)."""
    children = Path(f"/proc/{server_pid}/task/{server_pid}/children").read_text().split()
    pids = []
    for c in children:
        cmd = read_proc(int(c), "cmdline")
        if b"multiprocessing.spawn" in cmd or b"spawn_main" in cmd:
            pids.append(int(c))
    return pids


def test_two_workers_serve_with_the_head_deadline(artifacts: dict[str, Path]) -> None:
    """``DME_WORKERS=2``: two worker processes answer; the head deadline (built in each worker from the
    environment) still closes a silent connection; inference works."""
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_HEADER_TIMEOUT_S": str(HEADER_S), "DME_WORKERS": "2"}
    log = artifacts["root"] / "cli-workers.log"
    with serve_in_subprocess(artifacts["a"], env, log_path=log, ready_timeout_s=120) as u:
        port = urlparse(u).port
        server = next(pid for pid in python_pids() if f"DME_PORT={port}".encode() in read_proc(pid, "environ"))
        deadline = time.monotonic() + 60
        while len(worker_pids(server)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(worker_pids(server)) == 2, Path(log).read_text()[-2000:]
        import httpx

        # both workers ready: 20 answers 200 in a row (each request may land on either; the second worker may still
        # be loading its artifact when the first answered the launcher's readiness poll)
        in_a_row, deadline = 0, time.monotonic() + 60
        while in_a_row < 20 and time.monotonic() < deadline:
            if httpx.get(u + "/readyz", timeout=10).status_code == 200:
                in_a_row += 1
            else:
                in_a_row = 0
                time.sleep(0.2)
        assert in_a_row == 20, Path(log).read_text()[-2000:]
        pts = np.random.default_rng(0).random((200, 3), dtype=np.float32) * 0.1
        body = {"points": pts.tolist(), "instruction": "pull the handle"}
        r = httpx.post(u + "/v1/infer/part", json=body, timeout=30)
        assert r.status_code == 200, r.text
        with connect(u) as s:
            data, took = read_until_closed(s)
        assert data == b"" and HEADER_S * 0.8 <= took < HEADER_S + 3.0
        # each worker listens on its own SO_REUSEPORT socket: 16 connections opened at once land on both (the
        # kernel hashes their addresses; all on one worker has probability 2⁻¹⁵). uvicorn's shared socket gave
        # 32/0 splits, whichever worker woke first accepting the whole burst.
        import psutil

        socks = [connect(u) for _ in range(16)]
        try:
            for c in socks:
                c.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            for c in socks:
                assert b" 200 " in read_response(c).split(b"\r\n", 1)[0]
            per_worker = {
                w: sum(
                    1
                    for conn in psutil.Process(w).net_connections(kind="tcp")
                    if conn.status == psutil.CONN_ESTABLISHED and conn.laddr and conn.laddr.port == port
                )
                for w in worker_pids(server)
            }
        finally:
            for c in socks:
                c.close()
        assert sum(per_worker.values()) == 16 and min(per_worker.values()) >= 1, per_worker


def test_two_workers_fail_fast_when_the_port_is_taken(artifacts: dict[str, Path]) -> None:
    """A port already in use ends ``DME_WORKERS=2`` at once with uvicorn's startup-failure code and the reason,
    not in a loop of restarted workers."""
    import os
    import subprocess
    import sys

    from service.testing import REPO

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    env = {
        **os.environ,
        "DME_ARTIFACT": str(artifacts["a"]),
        "DME_MODEL_LOADER": LINEAR_LOADER,
        "DME_HOST": "127.0.0.1",
        "DME_PORT": str(port),
        "DME_WORKERS": "2",
        "PYTHONPATH": f"{REPO}:{REPO / 'clients'}",
    }
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "service"], cwd=REPO, env=env, capture_output=True, text=True, timeout=60
        )
    finally:
        taken.close()
    assert proc.returncode == 3, proc.stderr[-2000:]
    assert f"cannot listen on 127.0.0.1:{port}" in proc.stderr
