"""Overload: more concurrent clients than one worker can serve, with and without admission by estimated wait.

    python benchmarks/overload.py                                   # part and scene routes, 8→64 clients
    python benchmarks/overload.py --route part --concurrency 8 16 32 64 --seconds 10
    python benchmarks/overload.py --setting "after=" --setting "small budget=DME_MAX_WAIT_MS=20"

Each setting (``NAME=KEY=VALUE,KEY=VALUE``; default: ``before`` = ``DME_MAX_WAIT_MS=0``, the queue caps only,
and ``after`` = the defaults) gets its own server (``python -m service``, one worker, ``--artifact``), then each
route is driven by a ramp of closed-loop clients (``--concurrency``, each level ``--seconds``; raw asyncio on
uvloop, one keep-alive connection each): a client sends its next request when the last is answered, and after a
429 waits what its ``Retry-After`` says (as ``dme_client`` does; ``--backoff S`` replaces that with S seconds, 0 =
retry at once). Reported per level: admitted (200) requests, their p50 / p99 latency as the client saw it, how many
admitted requests the server itself timed over 100 ms (its ``dme_request_seconds`` histogram: the rest of a
client-seen p99 is spent outside the app, before it or in the operating system), the share of 429s, 429s
without a ``Retry-After`` header and every other outcome (errors). The load generator runs in
this process, on the same machine as the server.

Part requests send a synthetic part (raw float32), scene requests a synthetic scene up-sampled with jitter to
``--scene-points`` (``benchmarks/load_service.synthetic_inputs``).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import time
from pathlib import Path
from urllib.parse import urlencode, urlsplit
from urllib.request import urlopen

import numpy as np
import uvloop
from load_service import synthetic_inputs  # benchmarks/load_service.py (this script's directory is on sys.path)

from service.testing import serve_in_subprocess

DEFAULT_SETTINGS = ["before=DME_MAX_WAIT_MS=0", "after="]


def parse_setting(spec: str) -> tuple[str, dict[str, str]]:
    name, sep, rest = spec.partition("=")
    if not sep or not name:
        raise SystemExit(f"--setting {spec!r}: expected NAME=KEY=VALUE[,KEY=VALUE] (or NAME= for the defaults)")
    env: dict[str, str] = {}
    for kv in filter(None, rest.split(",")):
        key, eq, value = kv.partition("=")
        if not eq or not key.startswith("DME_"):
            raise SystemExit(f"--setting {spec!r}: {kv!r} is not DME_KEY=VALUE")
        env[key] = value
    return name, env


def http_request(url: str, path: str, body: bytes, params: dict[str, str]) -> bytes:
    """One keep-alive HTTP/1.1 POST, pre-encoded: the load generator only writes it and parses the answer's head."""
    host = urlsplit(url).netloc
    head = (
        f"POST {path}?{urlencode(params)} HTTP/1.1\r\nHost: {host}\r\n"
        f"Content-Type: application/octet-stream\r\nContent-Length: {len(body)}\r\n\r\n"
    )
    return head.encode("latin-1") + body


async def read_response(reader: asyncio.StreamReader) -> tuple[int, dict[str, str]]:
    """(status, lower-cased headers) of one answer; its body is read and dropped."""
    status_line = await reader.readline()
    if not status_line:
        raise ConnectionError("connection closed by the server")
    status = int(status_line.split(b" ", 2)[1])
    headers: dict[str, str] = {}
    while (line := await reader.readline()) not in (b"\r\n", b""):
        key, _, value = line.decode("latin-1").partition(":")
        headers[key.strip().lower()] = value.strip()
    await reader.readexactly(int(headers.get("content-length", "0")))
    return status, headers


async def ramp_level(
    url: str, request: bytes, clients: int, seconds: float, backoff: float | None
) -> dict[str, object]:
    """``clients`` closed-loop clients for ``seconds`` (one keep-alive connection each, reopened when the server
    closes it): admitted latencies (ms), 429s, other outcomes. A raw asyncio client, not httpx: on a small machine
    httpx's own CPU per request would be most of what is measured."""
    u = urlsplit(url)
    latencies: list[float] = []
    shed = 0
    no_retry_after = 0
    errors: dict[str, int] = {}
    stop_at = time.perf_counter() + seconds

    async def one_client() -> None:
        nonlocal shed, no_retry_after
        conn: tuple[asyncio.StreamReader, asyncio.StreamWriter] | None = None
        while time.perf_counter() < stop_at:
            t0 = time.perf_counter()
            try:
                if conn is None:
                    conn = await asyncio.open_connection(u.hostname, u.port)
                reader, writer = conn
                writer.write(request)
                status, headers = await read_response(reader)
            except (OSError, asyncio.IncompleteReadError, ValueError, IndexError) as exc:
                errors[type(exc).__name__] = errors.get(type(exc).__name__, 0) + 1
                if conn is not None:
                    conn[1].close()
                conn = None
                continue
            if headers.get("connection", "").lower() == "close":
                conn[1].close()
                conn = None
            if status == 200:
                latencies.append((time.perf_counter() - t0) * 1e3)
            elif status == 429:
                shed += 1
                retry_after = headers.get("retry-after")
                if retry_after is None or not retry_after.isdigit():
                    no_retry_after += 1
                wait = backoff if backoff is not None else float(retry_after or 1)
                if wait > 0:
                    await asyncio.sleep(min(wait, max(0.0, stop_at - time.perf_counter())))
            else:
                errors[str(status)] = errors.get(str(status), 0) + 1
        if conn is not None:
            conn[1].close()

    t_start = time.perf_counter()
    await asyncio.gather(*(one_client() for _ in range(clients)))
    elapsed = time.perf_counter() - t_start
    lat = np.array(latencies)
    total = len(lat) + shed + sum(errors.values())
    return {
        "admitted": len(lat),
        "rps": len(lat) / elapsed,
        "p50": float(np.percentile(lat, 50)) if len(lat) else float("nan"),
        "p99": float(np.percentile(lat, 99)) if len(lat) else float("nan"),
        "shed": shed,
        "shed_share": shed / total if total else 0.0,
        "no_retry_after": no_retry_after,
        "errors": errors,
    }


def slow_server_side(url: str, route: str, over_s: float = 0.1) -> int:
    """Requests to ``route`` the server itself timed over ``over_s`` so far (``dme_request_seconds`` histogram,
    from the first middleware to the answer; a 429 takes well under a millisecond, so these are admitted ones)."""
    from prometheus_client.parser import text_string_to_metric_families

    text = urlopen(url + "/metrics", timeout=10).read().decode()
    count = under = 0.0
    for family in text_string_to_metric_families(text):
        if family.name != "dme_request_seconds":
            continue
        for sample in family.samples:
            if sample.labels.get("route") != route:
                continue
            if sample.name.endswith("_count"):
                count = sample.value
            elif sample.name.endswith("_bucket") and float(sample.labels["le"]) == over_s:
                under = sample.value
    return int(count - under)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--artifact", type=Path, default=Path("artifacts/default"))
    ap.add_argument("--route", choices=["part", "scene", "both"], default="both")
    ap.add_argument("--concurrency", type=int, nargs="+", default=[8, 16, 32, 64])
    ap.add_argument("--seconds", type=float, default=10.0, help="per concurrency level")
    ap.add_argument("--scene-points", type=int, default=20_000)
    ap.add_argument("--setting", action="append", default=None, help="NAME=DME_KEY=VALUE,... (repeatable)")
    ap.add_argument("--backoff", type=float, default=None, help="seconds after a 429 (default: its Retry-After)")
    args = ap.parse_args()
    settings = [parse_setting(s) for s in (args.setting or DEFAULT_SETTINGS)]

    part, text, scene, origin, scene_text = synthetic_inputs(args.scene_points)
    routes = []
    if args.route in ("part", "both"):
        routes.append(("part", "/v1/infer/part", part, {"instruction": text, "k": "1"}))
    if args.route in ("scene", "both"):
        params = {"instruction": scene_text, "k": "1", "sensor_origin": ",".join(map(str, origin.tolist()))}
        routes.append(("scene", "/v1/infer", scene, params))
    print(
        f"# overload: {args.artifact}, 1 worker, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}, "
        f"{args.seconds:g} s per level, after a 429: "
        + ("its Retry-After" if args.backoff is None else f"{args.backoff:g} s")
        + f", scene {len(scene):,} points, part {len(part)} points"
    )
    print(
        "| setting | route | clients | admitted | req/s | p50 ms | p99 ms | server-side > 100 ms | 429 share "
        "| 429 w/o Retry-After | errors | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, env in settings:
        with serve_in_subprocess(args.artifact, env, ready_timeout_s=300) as url:
            for route, path, pts, params in routes:
                request = http_request(url, path, np.ascontiguousarray(pts, "<f4").tobytes(), params)
                uvloop.run(ramp_level(url, request, 2, 2.0, 0.0))  # warm-up
                for clients in args.concurrency:
                    load = os.getloadavg()[0]
                    slow0 = slow_server_side(url, path)
                    r = uvloop.run(ramp_level(url, request, clients, args.seconds, args.backoff))
                    slow = slow_server_side(url, path) - slow0
                    errs = sum(r["errors"].values()) if r["errors"] else 0  # type: ignore[union-attr]
                    print(
                        f"| {name} | {route} | {clients} | {r['admitted']} | {r['rps']:.1f} | {r['p50']:.1f} | "
                        f"{r['p99']:.1f} | {slow} | {r['shed_share']:.1%} | {r['no_retry_after']} | {errs} "
                        f"{r['errors'] or ''} | {load:.1f} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
