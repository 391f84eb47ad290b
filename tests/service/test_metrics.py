"""``/metrics`` over several workers: the supervisor's temporary ``PROMETHEUS_MULTIPROC_DIR`` makes every
worker's counts appear in a scrape answered by either, and is removed when the server stops.

    pytest tests/service/test_metrics.py
"""

from __future__ import annotations

import os
import re
import socket
import time
from pathlib import Path
from urllib.parse import urlparse

import httpx
import psutil

from index_builder.testing import LINEAR_LOADER
from service.metrics import MULTIPROC_ENV, Metrics
from service.testing import serve_in_subprocess


def request_count(text: str, route: str, status: str = "200") -> float:
    pat = re.compile(rf'^dme_requests_total\{{route="{re.escape(route)}",status="{status}"\}} (\S+)$', re.M)
    m = pat.search(text)
    return float(m.group(1)) if m else 0.0


def test_single_process_metrics_have_process_stats() -> None:
    assert os.environ.get(MULTIPROC_ENV) is None
    m = Metrics()
    m.requests.labels("/healthz", "200").inc()
    text = m.render().decode()
    assert request_count(text, "/healthz") == 1.0 and "process_cpu_seconds_total" in text


def test_two_workers_metrics_are_summed(artifacts: dict[str, Path]) -> None:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_WORKERS": "2"}
    log = artifacts["root"] / "metrics-workers.log"
    n = 40
    with serve_in_subprocess(artifacts["a"], env, log_path=log, ready_timeout_s=120) as url:
        u = urlparse(url)
        port = u.port
        server = next(
            p for p in psutil.process_iter(["environ"]) if (p.info["environ"] or {}).get("DME_PORT") == str(port)
        )
        workers: list[psutil.Process] = []
        deadline = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < deadline:
            workers = [c for c in server.children() if any("spawn_main" in a for a in c.cmdline())]
            time.sleep(0.2)
        assert len(workers) == 2, log.read_text()[-2000:]
        mdir = Path(workers[0].environ()[MULTIPROC_ENV])
        assert mdir.is_dir() and workers[1].environ()[MULTIPROC_ENV] == str(mdir)
        for _ in range(20):  # both workers up (connections land on either)
            assert httpx.get(url + "/readyz", timeout=10).status_code == 200
        before = request_count(httpx.get(url + "/metrics", timeout=10).text, "/v1/index")
        served_by: set[int] = set()
        for _ in range(n):  # a new connection each: the kernel spreads them over the two SO_REUSEPORT sockets
            with socket.create_connection((u.hostname, port), timeout=10) as s:
                s.sendall(b"GET /v1/index HTTP/1.1\r\nHost: x\r\n\r\n")
                buf = b""
                while b"\r\n\r\n" not in buf:
                    buf += s.recv(65536)
                assert b" 200 " in buf.split(b"\r\n", 1)[0], buf[:200]
                local = s.getsockname()  # answered, still kept alive: the worker that served it holds it
                for w in workers:
                    if any(c.raddr and tuple(c.raddr) == local for c in w.net_connections(kind="tcp")):
                        served_by.add(w.pid)
        assert served_by == {w.pid for w in workers}, served_by  # all on one worker: probability 2^-39
        pids_with_files = {int(m.group(1)) for f in mdir.iterdir() if (m := re.search(r"_(\d+)\.db$", f.name))}
        assert {w.pid for w in workers} <= pids_with_files, sorted(pids_with_files)
        for _ in range(6):  # every scrape, whichever worker answers it, counts the requests of both
            text = httpx.get(url + "/metrics", timeout=10).text
            assert request_count(text, "/v1/index") == before + n, text[:2000]
            assert "dme_library_size 24.0" in text or re.search(r"^dme_library_size \d", text, re.M), text
    assert not mdir.exists()  # the supervisor removed its directory
