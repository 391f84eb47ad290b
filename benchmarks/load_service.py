"""Service load test: fixed concurrency, binary payloads, requests/s, p50/p99 latency and errors.

    python benchmarks/load_service.py --artifact artifacts/default                 # starts its own server
    python benchmarks/load_service.py --url http://127.0.0.1:8000 --route part     # an already running one
    python benchmarks/load_service.py --artifact artifacts/default --concurrency 32 --seconds 30 --route both

Part requests send a synthetic part (points in its part frame, raw float32); scene requests send a scene of
``--scene-points`` points (a synthetic scene up-sampled with jitter to 100k by default). The load generator runs
in this process (asyncio + httpx) on the same machine as the server: on a small machine it competes for the CPU.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import time
from contextlib import ExitStack
from pathlib import Path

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
    url: str, path: str, body: bytes, params: dict[str, str], concurrency: int, seconds: float, timeout: float
) -> dict[str, float]:
    latencies: list[float] = []
    errors: dict[str, int] = {}
    stop_at = time.perf_counter() + seconds
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(base_url=url, timeout=timeout, limits=limits) as client:

        async def worker() -> None:
            while time.perf_counter() < stop_at:
                t0 = time.perf_counter()
                try:
                    r = await client.post(
                        path, content=body, params=params, headers={"Content-Type": "application/octet-stream"}
                    )
                    if r.status_code == 200:
                        latencies.append(time.perf_counter() - t0)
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
        "errors": sum(errors.values()),
        "error_kinds": errors,  # type: ignore[dict-item]
        "elapsed_s": elapsed,
    }


def server_cpu_seconds(url: str) -> float:
    """The server process's CPU seconds (its /metrics ``process_cpu_seconds_total``)."""
    for line in httpx.get(url + "/metrics").text.splitlines():
        if line.startswith("process_cpu_seconds_total"):
            return float(line.split()[-1])
    return float("nan")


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
    args = ap.parse_args()

    part, text, scene, origin, scene_text = synthetic_inputs(args.scene_points)
    with ExitStack() as stack:
        url = args.url
        if url is None:
            from service.testing import serve_in_subprocess

            env = dict(kv.split("=", 1) for kv in args.server_env)
            url = stack.enter_context(serve_in_subprocess(Path(args.artifact), env, ready_timeout_s=300))
        info = httpx.get(url + "/v1/index").json()
        print(f"# load test: {url}, artifact {info['artifact_version']} ({info['counts']['trajectories']} "
              f"trajectories), concurrency {args.concurrency}, {os.cpu_count()} CPUs")  # fmt: skip
        runs = []
        if args.route in ("part", "both"):
            runs.append(("/v1/infer/part", part, {"instruction": text, "k": "1"}, args.seconds))
        if args.route in ("scene", "both"):
            params = {"instruction": scene_text, "k": "1", "sensor_origin": ",".join(map(str, origin.tolist()))}
            runs.append(("/v1/infer", scene, params, args.scene_seconds or args.seconds))
        for path, pts, params, secs in runs:
            body = np.ascontiguousarray(pts, "<f4").tobytes()
            asyncio.run(run_load(url, path, body, params, min(4, args.concurrency), 2.0, args.timeout))  # warm-up
            cpu0 = server_cpu_seconds(url)
            res = asyncio.run(run_load(url, path, body, params, args.concurrency, secs, args.timeout))
            cpu_ms = (server_cpu_seconds(url) - cpu0) / max(1, res["requests"] + res["errors"]) * 1000
            print(
                f"{path:<16} {len(pts):>7} pts  {res['requests']:>6} ok in {res['elapsed_s']:.1f} s  "
                f"{res['rps']:8.1f} req/s  p50 {res['p50_ms']:8.1f} ms  p99 {res['p99_ms']:8.1f} ms  "
                f"errors {res['errors']} {res['error_kinds'] or ''}  server CPU {cpu_ms:.1f} ms/request"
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
