"""Scene-route latency end to end through the service: real-asset depth views of up to 150k points, one request at
a time, several servers side by side (issue 14's target: median <= 400 ms, worst <= 1 s on the 2-core box).

Every server gets the same requests, alternately (the first server first on even rounds, the last first on odd
ones), so load from other jobs falls on all alike. A request is a whole view of the scene benchmark
(``dme build-scenes``; the val split by default, the views with at least ``--min-points`` points) as raw float32
with its sensor origin and one of its instructions, ``k=1``, as a robot sends it. Latency is client side, HTTP,
parsing and answer included.

    python benchmarks/scene_latency.py --artifact now=artifacts/default
    python benchmarks/scene_latency.py --artifact now=artifacts/default --url main=http://127.0.0.1:8101 \\
        --rounds 3 --json runs/scene-latency.json
    python benchmarks/scene_latency.py --url main=... --url now=... --household-views 8   # + sparse household views

``--household-views N`` also sends the first N views of the household world (seed 0: the README's example scene
is the first; 30,000-point RealSense-like views of kitchen and home appliances, sparse after down-sampling), each
with its first instruction; their figures are printed apart from the benchmark views'.

``--artifact NAME=DIR`` starts ``python -m service`` from this checkout on DIR; ``--url NAME=URL`` uses a server
already running (e.g. the current main from a worktree: ``cd /tmp/main && PYTHONPATH=. python -m service
--artifact DIR --port 8101``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

import httpx
import numpy as np


def named(spec: str) -> tuple[str, str]:
    name, sep, value = spec.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"{spec!r}: expected NAME=VALUE")
    return name, value


def scene_requests(scenes_dir: str, split: str, min_points: int, limit: int) -> list[tuple[str, bytes, str]]:
    """(path with query, raw float32 body, scene id) for the views with at least ``min_points`` points."""
    from dme.data.scene_set import load_scene_set

    out = []
    for s in load_scene_set(scenes_dir, split=split):
        if len(s.points) < min_points or not s.instructions:
            continue
        ins = s.instructions[len(out) % len(s.instructions)]
        query = {"instruction": ins.text, "k": "1", "sensor_origin": ",".join(f"{v:.6f}" for v in s.sensor_origin)}
        out.append((f"/v1/infer?{urlencode(query)}", np.ascontiguousarray(s.points, "<f4").tobytes(), s.id))
        if len(out) >= limit:
            break
    return out


def household_requests(n: int) -> list[tuple[str, bytes, str]]:
    """The first ``n`` household-world views (seed 0, ``dme example-scene --object K``) with their first instruction."""
    from dme.data.synthetic import SyntheticConfig, generate

    if n <= 0:
        return []
    ds = generate(SyntheticConfig(world="household", seed=0, n_objects=n))
    out = []
    for oid in sorted(ds.scenes)[:n]:
        sc = ds.scenes[oid]
        pair = next((p for p in ds.pairs if p.object_id == oid), None)
        if pair is None:
            continue
        text = " ".join(pair.instruction.tokens)
        query = {"instruction": text, "k": "1", "sensor_origin": ",".join(f"{v:.6f}" for v in sc.sensor_origin)}
        out.append(
            (f"/v1/infer?{urlencode(query)}", np.ascontiguousarray(sc.points, "<f4").tobytes(), f"household/{oid}")
        )
    return out


def summary(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {
        "n": int(a.size),
        "median_ms": float(np.median(a)),
        "p90_ms": float(np.percentile(a, 90)),
        "max_ms": float(a.max()),
        "mean_ms": float(a.mean()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--artifact", type=named, action="append", default=[], help="NAME=DIR: start a server on DIR")
    ap.add_argument("--url", type=named, action="append", default=[], help="NAME=URL: a running server")
    ap.add_argument("--scenes", default=".cache/dme/scene-bench")
    ap.add_argument("--split", default="val", choices=("val", "test"))
    ap.add_argument("--min-points", type=int, default=140_000)
    ap.add_argument("--views", type=int, default=12, help="at most this many views")
    ap.add_argument("--rounds", type=int, default=3, help="every view is sent this many times to every server")
    ap.add_argument("--household-views", type=int, default=0, help="also this many household-world views (sparse)")
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--json", default=None, help="write the results (with every latency) to this file")
    args = ap.parse_args()
    if not args.artifact and not args.url:
        ap.error("give at least one --artifact NAME=DIR or --url NAME=URL")
    requests = scene_requests(args.scenes, args.split, args.min_points, args.views)
    if not requests:
        raise SystemExit(f"{args.scenes}: no {args.split} view with >= {args.min_points} points (dme build-scenes)")
    requests += household_requests(args.household_views)
    groups = {"benchmark": [i for i, r in enumerate(requests) if not r[2].startswith("household/")]}
    if args.household_views > 0:
        groups["household"] = [i for i, r in enumerate(requests) if r[2].startswith("household/")]
    from service.testing import serve_in_subprocess

    out: dict[str, Any] = {"cpus": os.cpu_count(), "load_start": os.getloadavg()[0], "servers": {}}
    with ExitStack() as stack:
        clients: dict[str, httpx.Client] = {}
        for name, art in args.artifact:
            url = stack.enter_context(serve_in_subprocess(Path(art), ready_timeout_s=300))
            clients[name] = stack.enter_context(httpx.Client(base_url=url, timeout=args.timeout))
        for name, url in args.url:
            clients[name] = stack.enter_context(httpx.Client(base_url=url, timeout=args.timeout))
        for name, c in clients.items():
            out["servers"][name] = {"version": c.get("/v1/index").json().get("artifact_version")}
        headers = {"Content-Type": "application/octet-stream"}
        names = list(clients)
        for c in clients.values():  # warm-up: first-request costs
            c.post(requests[0][0], content=requests[0][1], headers=headers).raise_for_status()
        lat: dict[str, list[float]] = {n: [] for n in names}
        which: list[int] = []  # the request index of every latency
        errors: dict[str, int] = dict.fromkeys(names, 0)
        for r in range(args.rounds):
            for i, (path, body, _) in enumerate(requests):
                order = names if (r * len(requests) + i) % 2 == 0 else names[::-1]
                for n in order:
                    t0 = time.perf_counter()
                    resp = clients[n].post(path, content=body, headers=headers)
                    ms = (time.perf_counter() - t0) * 1000
                    if resp.status_code != 200:
                        errors[n] += 1
                    lat[n].append(ms)
                which.append(i)
            print(f"round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
        for n in names:
            out["servers"][n].update(summary(lat[n]), errors=errors[n], latencies_ms=lat[n])
            of = np.asarray(which)
            ms_n = np.asarray(lat[n])
            out["servers"][n]["groups"] = {g: summary(list(ms_n[np.isin(of, idx)])) for g, idx in groups.items()}
    out["views"] = [sid for _, _, sid in requests]
    out["points"] = [len(b) // 12 for _, b, _ in requests]
    out["load_end"] = os.getloadavg()[0]
    for g in groups:
        for n in names:
            s = out["servers"][n]["groups"][g]
            print(
                f"{g:<10} {n:<10} median {s['median_ms']:7.1f}  p90 {s['p90_ms']:7.1f}  max {s['max_ms']:7.1f}  "
                f"mean {s['mean_ms']:7.1f} ms  (n {s['n']}, errors {out['servers'][n]['errors']} in all)"
            )
    print(
        f"# {len(requests)} views of {min(out['points']):,}-{max(out['points']):,} points, {out['cpus']} CPUs, "
        f"load {out['load_start']:.2f} -> {out['load_end']:.2f}"
    )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
