"""A reload on ``dme serve --workers 2`` reaches both workers before it answers; every answer after it names the
new version; a worker restarted after a reload serves the published artifact; the shared state's pieces.

    pytest tests/service/test_reload_sync.py
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import time
from pathlib import Path
from urllib.parse import urlparse

import httpx
import psutil
import pytest

from index_builder.artifact import verify_artifact
from index_builder.testing import LINEAR_LOADER
from service.reload_sync import PUBLISHED, ReloadSync
from service.testing import serve_in_subprocess

ADMIN_KEY = "admin-secret-123"


def versions_over_new_connections(url: str, n: int, workers: list[psutil.Process]) -> tuple[list[str], set[int]]:
    """``artifact_version`` of ``/v1/index`` over ``n`` new connections, and the pids of the workers that answered."""
    u = urlparse(url)
    versions, served_by = [], set()
    for _ in range(n):
        with socket.create_connection((u.hostname, u.port), timeout=10) as s:
            s.sendall(b"GET /v1/index HTTP/1.1\r\nHost: x\r\n\r\n")
            buf = b""
            while b"\r\n\r\n" not in buf:
                buf += s.recv(65536)
            head, _, body = buf.partition(b"\r\n\r\n")
            length = int(next(h.split(b":")[1] for h in head.split(b"\r\n") if h.lower().startswith(b"content-length")))
            while len(body) < length:
                body += s.recv(65536)
            assert b" 200 " in head.split(b"\r\n", 1)[0], head
            versions.append(json.loads(body)["artifact_version"])
            local = s.getsockname()
            for w in workers:
                if any(c.raddr and tuple(c.raddr) == local for c in w.net_connections(kind="tcp")):
                    served_by.add(w.pid)
    return versions, served_by


def worker_processes(port: int, n: int) -> list[psutil.Process]:
    server = next(p for p in psutil.process_iter(["environ"]) if (p.info["environ"] or {}).get("DME_PORT") == str(port))
    deadline = time.monotonic() + 60
    workers: list[psutil.Process] = []
    while time.monotonic() < deadline:
        workers = [c for c in server.children() if any("spawn_main" in a for a in c.cmdline())]
        if len(workers) == n:
            break
        time.sleep(0.2)
    return workers


def test_reload_reaches_every_worker(artifacts: dict[str, Path], tmp_path: Path) -> None:
    va = verify_artifact(artifacts["a"])["artifact_version"]
    vb = verify_artifact(artifacts["b"])["artifact_version"]
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_WORKERS": "2", "DME_ADMIN_API_KEY": ADMIN_KEY}
    log = tmp_path / "server.log"
    with serve_in_subprocess(artifacts["a"], env, log_path=log, ready_timeout_s=120) as url:
        workers = worker_processes(urlparse(url).port, 2)
        assert len(workers) == 2, log.read_text()[-2000:]
        for _ in range(20):  # both up
            assert httpx.get(url + "/readyz", timeout=10).status_code == 200
        before, _ = versions_over_new_connections(url, 10, workers)
        assert set(before) == {va}
        r = httpx.post(url + "/v1/admin/reload", json={"artifact": str(artifacts["b"])},
                       headers={"X-API-Key": ADMIN_KEY}, timeout=60)  # fmt: skip
        assert r.status_code == 200, r.text
        out = r.json()
        assert out["artifact_version"] == vb and out["previous_version"] == va
        assert out["workers"] == {str(w.pid): vb for w in sorted(workers, key=lambda w: w.pid)}
        after, served_by = versions_over_new_connections(url, 40, workers)
        assert set(after) == {vb}, after  # at once: the reload answered only when both served it
        assert served_by == {w.pid for w in workers}  # both answered (all on one: probability 2^-39)
        # a bad artifact is refused by the worker that got it; nothing is published, both keep serving b
        r = httpx.post(url + "/v1/admin/reload", json={"artifact": str(tmp_path / "nowhere")},
                       headers={"X-API-Key": ADMIN_KEY}, timeout=60)  # fmt: skip
        assert r.status_code == 422 and f"still serving {vb}" in r.json()["detail"]
        # a worker killed after the reload is restarted by the supervisor and serves b, not its DME_ARTIFACT a
        victim = workers[0]
        os.kill(victim.pid, signal.SIGKILL)
        victim.wait(10)
        deadline = time.monotonic() + 90
        fresh: list[psutil.Process] = []
        while time.monotonic() < deadline:
            fresh = [w for w in worker_processes(urlparse(url).port, 2) if w.pid != victim.pid]
            if len(fresh) == 2:
                break
            time.sleep(0.2)
        assert len(fresh) == 2, log.read_text()[-2000:]
        newcomer = next(w for w in fresh if w.pid not in {x.pid for x in workers})
        while time.monotonic() < deadline and not any(
            c.status == psutil.CONN_LISTEN for c in newcomer.net_connections(kind="tcp")
        ):
            time.sleep(0.2)  # it loads the artifact before it listens
        for _ in range(20):
            r = httpx.get(url + "/readyz", timeout=10)
            assert r.status_code == 200, (r.text, log.read_text()[-3000:])
        again, served_by = versions_over_new_connections(url, 40, fresh)
        assert set(again) == {vb}, again
        assert served_by == {w.pid for w in fresh}


def test_published_state_pieces(tmp_path: Path) -> None:
    a = ReloadSync(tmp_path, pid=os.getpid(), supervisor=111)
    b = ReloadSync(tmp_path, pid=os.getppid(), supervisor=111)
    stranger = ReloadSync(tmp_path, pid=os.getpid(), supervisor=222)  # another server run's directory
    assert a.published() is None and not a.changed()
    assert a.publish("/x/art", "v1") == 1 and a.publish("/x/art2", "v2") == 2
    assert b.changed() and not b.changed()
    assert b.published() is not None and b.published().version == "v2"
    assert stranger.published() is None
    a.acknowledge(2, "v2")
    b.acknowledge(1, "v1")
    (tmp_path / "worker-999999.json").write_text(json.dumps({"pid": 999999, "supervisor": 111, "seq": 9}))
    acks = a.acknowledgements()
    assert set(acks) == {os.getpid(), os.getppid()}  # the dead pid's file is dropped
    assert not (tmp_path / "worker-999999.json").exists()
    assert json.loads((tmp_path / PUBLISHED).read_text())["supervisor"] == 111

    async def locks() -> list[str]:
        order: list[str] = []

        async def hold(name: str, sync: ReloadSync, s: float) -> None:
            async with sync.lock(5):
                order.append(f"{name}+")
                await asyncio.sleep(s)
                order.append(f"{name}-")

        await asyncio.gather(hold("a", a, 0.2), hold("b", ReloadSync(tmp_path, supervisor=111), 0.0))
        with pytest.raises(TimeoutError):
            async with a.lock(5), ReloadSync(tmp_path, supervisor=111).lock(0.1):
                pass
        return order

    order = asyncio.run(locks())
    assert order in (["a+", "a-", "b+", "b-"], ["b+", "b-", "a+", "a-"])  # never interleaved

    async def follow() -> list[str]:
        loaded: list[str] = []
        current = {"v": "v2"}

        async def reload(path: str) -> str:
            loaded.append(path)
            current["v"] = "v3"
            return "v3"

        c = ReloadSync(tmp_path, pid=os.getpid(), supervisor=111)
        task = asyncio.create_task(c.follow(lambda: current["v"], reload, 0.01))
        await asyncio.sleep(0.05)
        assert loaded == [] and c.seen_seq == 2  # already serves v2: acknowledged, not reloaded
        a.publish("/x/art3", "v3")
        await asyncio.sleep(0.1)
        task.cancel()
        return loaded

    assert asyncio.run(follow()) == ["/x/art3"]
    assert a.acknowledgements()[os.getpid()]["version"] == "v3"
