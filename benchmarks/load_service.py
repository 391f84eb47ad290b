"""Service load test: fixed concurrency, binary payloads, requests/s, p50/p99 latency and errors.

    python benchmarks/load_service.py --artifact artifacts/default                 # starts its own server
    python benchmarks/load_service.py --url http://127.0.0.1:8000 --route part     # an already running one
    python benchmarks/load_service.py --artifact artifacts/default --concurrency 32 --seconds 30 --route both
    python benchmarks/load_service.py --driver both --workers 2      # + wrk (apt-get install wrk), 2 workers
    python benchmarks/load_service.py --driver wrk --route part --repeats 5    # 5 runs and their median

Part requests send a synthetic part (points in its part frame, raw float32); scene requests send a scene of
``--scene-points`` points (a synthetic scene up-sampled with jitter to 100k by default). The default load
generator runs in this process (asyncio + httpx) on the same machine as the server: on a small machine it
competes for the CPU. ``--driver wrk`` drives the same requests with wrk (one thread, ``--concurrency``
connections, ``benchmarks/wrk_post.lua``), which costs far less CPU; ``both`` runs httpx then wrk.

``--workers N`` (N > 1) starts the server as ``python -m service`` with ``DME_WORKERS=N`` (what ``dme serve
--workers N`` runs): each worker has its own micro-batcher; ``/metrics`` sums the workers (multiprocess mode)
but has no process CPU, so the server CPU is then read from /proc over the whole process tree.

Overload (load shedding, ``DME_MAX_QUEUE``): run more clients than the server can serve; requests refused with
429 are counted apart (``429 N``), the percentiles are of the admitted requests, ``errors`` are everything else::

    python benchmarks/load_service.py --route part --concurrency 256 --seconds 20 --server-env DME_MAX_QUEUE=32
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from urllib.parse import urlencode

import httpx
import numpy as np


def synthetic_inputs(scene_points: int) -> tuple[np.ndarray, str, np.ndarray, np.ndarray, str]:
    from dme.data import load_dataset

    ds = load_dataset("synthetic", n_objects=3)
    pair = next(p for p in ds.pairs if p.part is not None)
    scene = ds.scenes[pair.object_id]
    pts = scene.points
    rng = np.random.default_rng(0)
    reps = int(np.ceil(scene_points / len(pts)))
    big = np.concatenate([pts + rng.normal(scale=0.0015, size=pts.shape).astype(np.float32) for _ in range(reps)])
    text = pair.instruction.text or " ".join(pair.instruction.tokens)
    return pair.part.points, text, big[:scene_points].astype("<f4"), scene.sensor_origin, text  # type: ignore[union-attr]


async def run_load(
    url: str,
    path: str,
    body: bytes,
    params: dict[str, str],
    concurrency: int,
    seconds: float,
    timeout: float,
    shed_backoff_s: float = 0.0,
) -> dict[str, float]:
    """Closed loop: ``concurrency`` clients, each sending the next request when its last one is answered (after
    ``shed_backoff_s`` when it was shed with 429). Latency percentiles are of the admitted (200) requests."""
    latencies: list[float] = []
    shed = 0
    errors: dict[str, int] = {}
    stop_at = time.perf_counter() + seconds
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(base_url=url, timeout=timeout, limits=limits) as client:

        async def worker() -> None:
            nonlocal shed
            while time.perf_counter() < stop_at:
                t0 = time.perf_counter()
                try:
                    r = await client.post(
                        path, content=body, params=params, headers={"Content-Type": "application/octet-stream"}
                    )
                    if r.status_code == 200:
                        latencies.append(time.perf_counter() - t0)
                    elif r.status_code == 429:
                        shed += 1
                        if shed_backoff_s > 0:
                            await asyncio.sleep(shed_backoff_s)
                    else:
                        errors[str(r.status_code)] = errors.get(str(r.status_code), 0) + 1
                except httpx.HTTPError as exc:
                    errors[type(exc).__name__] = errors.get(type(exc).__name__, 0) + 1

        t_start = time.perf_counter()
        await asyncio.gather(*(worker() for _ in range(concurrency)))
        elapsed = time.perf_counter() - t_start
    lat = np.array(latencies) * 1000
    return {
        "requests": len(lat),
        "rps": len(lat) / elapsed,
        "p50_ms": float(np.percentile(lat, 50)) if len(lat) else float("nan"),
        "p99_ms": float(np.percentile(lat, 99)) if len(lat) else float("nan"),
        "mean_ms": float(lat.mean()) if len(lat) else float("nan"),
        "shed": shed,
        "errors": sum(errors.values()),
        "error_kinds": errors,  # type: ignore[dict-item]
        "elapsed_s": elapsed,
    }


def run_wrk(
    url: str, path: str, body: bytes, params: dict[str, str], concurrency: int, seconds: float, timeout: float
) -> dict[str, float]:
    """The same closed loop as :func:`run_load`, driven by wrk (one thread, ``concurrency`` connections)."""
    wrk = shutil.which("wrk")
    if wrk is None:
        raise SystemExit("--driver wrk: wrk is not installed (apt-get install -y wrk)")
    with tempfile.NamedTemporaryFile(suffix=".f32") as f:
        f.write(body)
        f.flush()
        env = {**os.environ, "DME_WRK_BODY": f.name, "DME_WRK_PATH": f"{path}?{urlencode(params)}"}
        script = str(Path(__file__).with_name("wrk_post.lua"))
        cmd = [wrk, "-t1", f"-c{concurrency}", f"-d{seconds:g}s", f"--timeout={timeout:g}s", "-s", script, url]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("WRK_JSON "))
    r = json.loads(line[len("WRK_JSON ") :])
    ok = int(r["statuses"].get("200", 0))
    errors = {k: int(v) for k, v in r["statuses"].items() if k not in ("200", "429")}
    errors.update({k: int(r[k]) for k in ("connect", "read", "write", "timeout") if r[k]})
    elapsed = r["duration_us"] / 1e6
    return {
        "requests": ok,
        "rps": ok / elapsed,
        "p50_ms": r["p50_us"] / 1e3,
        "p99_ms": r["p99_us"] / 1e3,
        "mean_ms": r["mean_us"] / 1e3,  # wrk's latencies include the 429 answers
        "shed": int(r["statuses"].get("429", 0)),
        "errors": sum(errors.values()),
        "error_kinds": errors,  # type: ignore[dict-item]
        "elapsed_s": elapsed,
    }


def connections_per_worker(pid: int | None) -> dict[int, int]:
    """Established connections of each worker process of the supervisor ``pid`` (empty for one process)."""
    if pid is None:
        return {}
    try:
        import psutil

        children = psutil.Process(pid).children()
        return {
            c.pid: sum(1 for k in c.net_connections(kind="tcp") if k.status == psutil.CONN_ESTABLISHED)
            for c in children
            if any("spawn_main" in a for a in c.cmdline())
        }
    except Exception:  # psutil missing or a worker gone: the split is informational only
        return {}


def server_cpu_seconds(url: str, pid: int | None = None) -> float:
    """The server's CPU seconds: its /metrics ``process_cpu_seconds_total``, or with ``pid`` the /proc CPU time of
    that process and all its descendants (several uvicorn workers)."""
    if pid is not None:
        return _tree_cpu_seconds(pid)
    for line in httpx.get(url + "/metrics").text.splitlines():
        if line.startswith("process_cpu_seconds_total"):
            return float(line.split()[-1])
    return float("nan")


def _tree_cpu_seconds(pid: int) -> float:
    tick = os.sysconf("SC_CLK_TCK")
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError, IndexError):
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                children.setdefault(ppid, []).append(int(d.name))
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        with contextlib.suppress(OSError, IndexError):
            f = (Path("/proc") / str(p) / "stat").read_text().rsplit(")", 1)[1].split()
            total += (int(f[11]) + int(f[12])) / tick  # utime + stime
        todo.extend(children.get(p, []))
    return total


@contextlib.contextmanager
def serve_workers(artifact: Path, env: dict[str, str], workers: int) -> Iterator[tuple[str, int]]:
    """``python -m service`` with ``DME_WORKERS=N`` on a free port: (url, pid of the supervisor)."""
    from service.testing import REPO, free_port, stop_process

    port = free_port()
    child_env = {**os.environ, "DME_ARTIFACT": str(artifact), "DME_LOG_LEVEL": "warning", **env}
    child_env.update({"DME_HOST": "127.0.0.1", "DME_PORT": str(port), "DME_WORKERS": str(workers)})
    child_env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(REPO / "clients"), child_env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "service"], cwd=REPO, env=child_env)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 300
        ready = 0
        while ready < 3 * workers:  # every worker answers ready (connections land on them at random)
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the multi-worker server did not come up")
            with contextlib.suppress(httpx.TransportError):
                ready = ready + 1 if httpx.get(url + "/readyz", timeout=2).status_code == 200 else 0
            time.sleep(0.05 if ready else 0.5)
        yield url, proc.pid
    finally:
        stop_process(proc, 30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--url", default=None, help="a running service (default: start one on --artifact)")
    ap.add_argument("--artifact", default="artifacts/default")
    ap.add_argument("--route", choices=["part", "scene", "both"], default="both")
    ap.add_argument("--concurrency", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--scene-seconds", type=float, default=None, help="duration of the scene run (default --seconds)")
    ap.add_argument("--scene-points", type=int, default=100_000)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--server-env", action="append", default=[], metavar="KEY=VALUE", help="DME_* for the server")
    ap.add_argument("--driver", choices=["httpx", "wrk", "both"], default="httpx", help="load generator")
    ap.add_argument("--workers", type=int, default=1, help="uvicorn workers of the started server")
    ap.add_argument("--repeats", type=int, default=1, help="runs per route and driver; the median is printed too")
    ap.add_argument(
        "--shed-backoff", type=float, default=0.0, help="seconds an httpx client waits after a 429 (default: none)"
    )
    args = ap.parse_args()

    part, text, scene, origin, scene_text = synthetic_inputs(args.scene_points)
    with ExitStack() as stack:
        url, pid = args.url, None
        env = dict(kv.split("=", 1) for kv in args.server_env)
        if url is None and args.workers > 1:
            url, pid = stack.enter_context(serve_workers(Path(args.artifact), env, args.workers))
        elif url is None:
            from service.testing import serve_in_subprocess

            url = stack.enter_context(serve_in_subprocess(Path(args.artifact), env, ready_timeout_s=300))
        info = httpx.get(url + "/v1/index").json()
        print(f"# load test: {url}, artifact {info['artifact_version']} ({info['counts']['trajectories']} "
              f"trajectories), concurrency {args.concurrency}, {os.cpu_count()} CPUs, "
              f"{args.workers} worker(s)")  # fmt: skip
        runs = []
        if args.route in ("part", "both"):
            runs.append(("/v1/infer/part", part, {"instruction": text, "k": "1"}, args.seconds))
        if args.route in ("scene", "both"):
            params = {"instruction": scene_text, "k": "1", "sensor_origin": ",".join(map(str, origin.tolist()))}
            runs.append(("/v1/infer", scene, params, args.scene_seconds or args.seconds))
        drivers = ["httpx", "wrk"] if args.driver == "both" else [args.driver]
        for path, pts, params, secs in runs:
            body = np.ascontiguousarray(pts, "<f4").tobytes()
            asyncio.run(run_load(url, path, body, params, min(4, args.concurrency), 2.0, args.timeout))  # warm-up
            for driver in drivers:
                results = []
                for _ in range(args.repeats):
                    load0 = os.getloadavg()[0]
                    cpu0 = server_cpu_seconds(url, pid)
                    split: dict[int, int] = {}
                    probe = threading.Timer(min(1.0, secs / 2), lambda s=split: s.update(connections_per_worker(pid)))
                    probe.start()
                    if driver == "wrk":
                        res = run_wrk(url, path, body, params, args.concurrency, secs, args.timeout)
                    else:
                        res = asyncio.run(
                            run_load(url, path, body, params, args.concurrency, secs, args.timeout, args.shed_backoff)
                        )
                    probe.join()
                    cpu_ms = (server_cpu_seconds(url, pid) - cpu0) / max(1, res["requests"] + res["errors"]) * 1000
                    results.append(res)
                    print(
                        f"{path:<16} {driver:<5} {len(pts):>7} pts  {res['requests']:>6} ok in "
                        f"{res['elapsed_s']:.1f} s  {res['rps']:8.1f} req/s  p50 {res['p50_ms']:8.1f} ms  "
                        f"p99 {res['p99_ms']:8.1f} ms  429 {res['shed']}  "
                        f"errors {res['errors']} {res['error_kinds'] or ''}  "
                        f"server CPU {cpu_ms:.2f} ms/request  load {load0:.2f} -> {os.getloadavg()[0]:.2f}"
                        + (f"  connections per worker {sorted(split.values())}" if len(split) > 1 else ""),
                        flush=True,
                    )
                if len(results) > 1:
                    med = {k: float(np.median([r[k] for r in results])) for k in ("rps", "p50_ms", "p99_ms")}
                    print(
                        f"{path:<16} {driver:<5} median of {len(results)}: {med['rps']:8.1f} req/s  "
                        f"p50 {med['p50_ms']:8.1f} ms  p99 {med['p99_ms']:8.1f} ms  "
                        f"429 {sum(int(r['shed']) for r in results)}  errors {sum(int(r['errors']) for r in results)}",
                        flush=True,
                    )
        m = httpx.get(url + "/metrics").text
        stage = [
            ln
            for ln in m.splitlines()
            if ln.startswith("dme_stage_seconds_sum") or ln.startswith("dme_stage_seconds_count")
        ]
        print("# server stage totals:", "; ".join(s.replace("dme_stage_seconds_", "") for s in stage))


if __name__ == "__main__":
    main()
