"""Reload under load with several workers: N clients send part requests while an artifact reload runs mid-way;
counts failed requests and, after the reload answered, any answer that still names the old version.

    python benchmarks/reload_under_load.py --artifact A --new B                        # starts dme serve --workers 2
    python benchmarks/reload_under_load.py --artifact A --new B --workers 2 --concurrency 16 --seconds 20
    python benchmarks/reload_under_load.py --tiny --library tests/fixtures/user_library   # self-contained (below)

``--tiny``: A = a tiny artifact (``index_builder.testing``, stand-in linear model), B = A with the ``--library``
demonstrations added (``dme build-index --base A --add DIR``: library version 2); the server then uses the
stand-in model loader. Each client opens a new connection per request (``Connection: close``), so requests
spread over the workers' ``SO_REUSEPORT`` sockets, and sends the knob of the fixture (or random points) as raw
float32 with ``instruction=turn the knob``. Printed as JSON: requests, failures by status and by phase, versions
seen before, during and after the reload (by the time each request was *sent*), the reload's answer and latency.
A 429 is the server's load shedding (``DME_MAX_QUEUE``, ``DME_MAX_WAIT_MS``), counted as a failure here; pass
``--server-env DME_MAX_WAIT_MS=...`` to move the shedding out of the way of what is measured. Exit code 0 when
nothing failed and no answer sent after the reload answered named the old version.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
ADMIN_KEY = "bench-admin-key-123"


async def client_loop(url: str, body: bytes, stop: float, log: list[tuple[float, float, int, str]]) -> None:
    params = {"instruction": "turn the knob", "k": "1"}
    headers = {"Content-Type": "application/octet-stream", "Connection": "close"}
    async with httpx.AsyncClient(timeout=30.0, limits=httpx.Limits(max_keepalive_connections=0)) as http:
        while time.monotonic() < stop:
            sent = time.monotonic()
            try:
                r = await http.post(url + "/v1/infer/part", content=body, params=params, headers=headers)
                version = r.json().get("artifact_version", "") if r.status_code == 200 else ""
                log.append((sent, time.monotonic(), r.status_code, version))
            except httpx.HTTPError as exc:
                log.append((sent, time.monotonic(), -1, type(exc).__name__))


async def scenario(url: str, new: str, concurrency: int, seconds: float, body: bytes) -> dict[str, object]:
    log: list[tuple[float, float, int, str]] = []
    t0 = time.monotonic()
    stop = t0 + seconds
    clients = [asyncio.create_task(client_loop(url, body, stop, log)) for _ in range(concurrency)]
    await asyncio.sleep(seconds / 2)
    async with httpx.AsyncClient(timeout=300.0) as http:
        r0 = time.monotonic()
        r = await http.post(url + "/v1/admin/reload", json={"artifact": new}, headers={"X-API-Key": ADMIN_KEY})
        r1 = time.monotonic()
    await asyncio.gather(*clients)
    answer = r.json()
    new_version = answer.get("artifact_version")
    old_version = answer.get("previous_version")

    def versions(rows: list[tuple[float, float, int, str]]) -> dict[str, int]:
        c = Counter("new" if v == new_version else "old" if v == old_version else v for _, _, s, v in rows if s == 200)
        return dict(c)

    before = [x for x in log if x[0] < r0]
    during = [x for x in log if r0 <= x[0] < r1]
    after = [x for x in log if x[0] >= r1]
    failures = Counter(str(s) for _, _, s, _ in log if s != 200)
    phases = {"before": before, "during": during, "after": after}
    failures_by_phase = {k: sum(1 for x in rows if x[2] != 200) for k, rows in phases.items()}
    lat = np.array([b - a for a, b, s, _ in log if s == 200]) * 1000.0
    return {
        "requests": len(log),
        "failed": sum(failures.values()),
        "failures_by_status": dict(failures),
        "failures_by_phase_sent": failures_by_phase,
        "reload_status": r.status_code,
        "reload_s": round(r1 - r0, 3),
        "reload_answer": answer,
        "versions_sent_before_reload": versions(before),
        "versions_sent_during_reload": versions(during),
        "versions_sent_after_reload": versions(after),
        "old_version_after_reload": sum(1 for _, _, s, v in after if s == 200 and v != new_version),
        "p50_ms": round(float(np.percentile(lat, 50)), 1) if lat.size else None,
        "p99_ms": round(float(np.percentile(lat, 99)), 1) if lat.size else None,
        "req_per_s": round(len(log) / seconds, 1),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--artifact", help="the artifact the server starts with")
    p.add_argument("--new", help="the artifact reloaded mid-way")
    p.add_argument("--tiny", action="store_true", help="build a tiny artifact and its --library extension")
    p.add_argument("--library", default=str(REPO / "tests/fixtures/user_library"), help="with --tiny: added demos")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--concurrency", type=int, default=16)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--server-env", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()

    from service.testing import serve_in_subprocess

    env = {"DME_WORKERS": str(args.workers), "DME_ADMIN_API_KEY": ADMIN_KEY, "DME_ACCESS_LOG": "false"}
    env.update(kv.split("=", 1) for kv in args.server_env)
    with tempfile.TemporaryDirectory() as tmp:
        if args.tiny:
            from index_builder.testing import LINEAR_LOADER, build_tiny_artifact, load_linear_model
            from index_builder.user_library import extend_artifact

            args.artifact, args.new = f"{tmp}/a", f"{tmp}/b"
            build_tiny_artifact(args.artifact)
            extend_artifact(args.artifact, args.library, args.new, model_loader=load_linear_model)
            env.setdefault("DME_MODEL_LOADER", LINEAR_LOADER)
        if not (args.artifact and args.new):
            p.error("give --artifact and --new, or --tiny")
        knob = Path(args.library) / "parts/knob.npy"
        pts = np.load(knob) if knob.is_file() else np.random.default_rng(0).normal(0, 0.02, (200, 3))
        body = np.ascontiguousarray(pts, "<f4").tobytes()
        log_path = Path(tmp) / "server.log"
        with serve_in_subprocess(args.artifact, env, ready_timeout_s=180, log_path=log_path) as url:
            for _ in range(10 * args.workers):  # every worker up
                httpx.get(url + "/readyz", timeout=10).raise_for_status()
            out = asyncio.run(scenario(url, args.new, args.concurrency, args.seconds, body))
        out.update(workers=args.workers, concurrency=args.concurrency, seconds=args.seconds)
    print(json.dumps(out, indent=2))
    return 0 if out["failed"] == 0 and out["old_version_after_reload"] == 0 and out["reload_status"] == 200 else 1


if __name__ == "__main__":
    raise SystemExit(main())
