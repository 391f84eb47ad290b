"""Run the real service in a child uvicorn process on a free port (tests, benchmarks, smoke checks).

with serve_in_subprocess(artifact_dir, env={"DME_MODEL_LOADER": "index_builder.testing:load_linear_model"}) as url:
    DMEClient(url).infer_part(points, "pull the handle")
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stop_process(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``grace_s`` seconds; waits for the process to end."""
    proc.terminate()
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@contextlib.contextmanager
def serve_in_subprocess(
    artifact: Path | str,
    env: Mapping[str, str] | None = None,
    port: int | None = None,
    ready_timeout_s: float = 60.0,
    wait_ready: bool = True,
    log_path: Path | None = None,
) -> Iterator[str]:
    """Start ``python -m service`` (uvicorn) with ``DME_*`` settings from ``env``; yield its base URL."""
    port = port or free_port()
    child_env = {**os.environ, "DME_ARTIFACT": str(artifact), "DME_HOST": "127.0.0.1", "DME_PORT": str(port)}
    child_env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(REPO / "clients"), child_env.get("PYTHONPATH", "")])
    child_env.setdefault("DME_LOG_LEVEL", "warning")
    child_env.update(env or {})
    log = open(log_path, "wb") if log_path else subprocess.DEVNULL  # noqa: SIM115
    proc = subprocess.Popen([sys.executable, "-m", "service"], cwd=REPO, env=child_env, stdout=log, stderr=log)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + ready_timeout_s
        path = "/readyz" if wait_ready else "/healthz"
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"service exited with code {proc.returncode} before it was up")
            try:
                if httpx.get(url + path, timeout=1.0).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise TimeoutError(f"service at {url} not up after {ready_timeout_s} s")
            time.sleep(0.1)
        yield url
    finally:
        stop_process(proc)
        if log_path:
            log.close()  # type: ignore[union-attr]
