"""Part-route and scene-route latency of two artifacts side by side: a bag-of-words one and a sentence-encoder one.

Both services run at once (``python -m service``, one worker each, default settings) and get the same requests
one at a time, alternately (bow first on even requests, minilm first on odd ones), so load from other jobs on the
box falls on both alike. Each request carries an instruction neither server has seen — the synthetic set's
instructions reworded by :mod:`dme.data.paraphrase` (kind, seed) — so the encoder's per-text memo never answers and
every minilm request pays for one encoding. ``--repeat-text`` also times one fixed instruction (after a warm-up
request, the memo answers: what is left is everything but the encoder). Per route it prints the median, p90 and
mean latency (ms, client side, HTTP included) of each artifact and the median of the paired differences.

    python benchmarks/language_latency.py --bow artifacts/default --minilm artifacts/minilm
    python benchmarks/language_latency.py --bow A --minilm B --part-requests 200 --scene-requests 20 \\
        --scene-points 30000 --repeat-text --json runs/latency.json

Inputs: the synthetic part and up-sampled scene of ``benchmarks/load_service.py`` (:func:`synthetic_inputs`).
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

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from load_service import synthetic_inputs


def unique_instructions(n: int, skip: set[str]) -> list[str]:
    """``n`` distinct instructions (tokenised form), none in ``skip``: the synthetic set's texts reworded."""
    from dme.data import load_dataset
    from dme.data.paraphrase import KINDS, reword
    from dme.language import tokenize

    base = sorted({p.instruction.text or " ".join(p.instruction.tokens) for p in load_dataset("synthetic").pairs})
    vocab = sorted({w for t in base for w in tokenize(t)})
    out: list[str] = []
    seen = set(skip)
    for seed in range(1000):
        for kind in KINDS:
            for t in base:
                r = reword(t, kind, seed, vocab)
                if r not in seen:
                    seen.add(r)
                    out.append(r)
                    if len(out) == n:
                        return out
    raise RuntimeError(f"only {len(out)} distinct rewordings")


def timed_post(client: httpx.Client, path: str, body: bytes, params: dict[str, str]) -> float:
    t0 = time.perf_counter()
    r = client.post(path, content=body, params=params, headers={"Content-Type": "application/octet-stream"})
    ms = (time.perf_counter() - t0) * 1e3
    if r.status_code != 200:
        raise RuntimeError(f"{path}: HTTP {r.status_code}: {r.text[:300]}")
    return ms


def summary(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {
        "n": len(a),
        "median_ms": float(np.median(a)),
        "p90_ms": float(np.percentile(a, 90)),
        "mean_ms": float(a.mean()),
    }


def run_route(
    clients: dict[str, httpx.Client],
    path: str,
    body: bytes,
    params: dict[str, str],
    texts: list[str],
) -> dict[str, Any]:
    """Each text once to every server, alternating which server goes first."""
    names = list(clients)
    times: dict[str, list[float]] = {n: [] for n in names}
    for i, text in enumerate(texts):
        for n in names if i % 2 == 0 else names[::-1]:
            times[n].append(timed_post(clients[n], path, body, {**params, "instruction": text}))
    diff = np.asarray(times[names[1]]) - np.asarray(times[names[0]])
    return {
        **{n: summary(t) for n, t in times.items()},
        f"{names[1]}_minus_{names[0]}_median_ms": float(np.median(diff)),
        "raw_ms": times,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bow", required=True, help="artifact with the bag of words")
    ap.add_argument("--minilm", required=True, help="artifact with the sentence encoder")
    ap.add_argument("--part-requests", type=int, default=200)
    ap.add_argument("--scene-requests", type=int, default=20)
    ap.add_argument("--scene-points", type=int, default=30_000)
    ap.add_argument("--repeat-text", action="store_true", help="also time one fixed instruction per route")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--json", default=None, help="write the results (with every latency) to this file")
    args = ap.parse_args()
    for a in (args.bow, args.minilm):
        if not (Path(a) / "manifest.json").is_file():
            raise SystemExit(f"{a}: not an artifact directory (no manifest.json)")
    from service.testing import serve_in_subprocess

    part, text, scene, origin, _ = synthetic_inputs(args.scene_points)
    texts = unique_instructions(args.part_requests + args.scene_requests + 2, {text})
    warm_part, warm_scene = texts[-2:]
    out: dict[str, Any] = {"cpus": os.cpu_count(), "load_start": os.getloadavg()[0], "artifacts": {}}
    with ExitStack() as stack:
        clients: dict[str, httpx.Client] = {}
        for name, art in (("bow", args.bow), ("minilm", args.minilm)):
            url = stack.enter_context(serve_in_subprocess(Path(art), ready_timeout_s=300))
            clients[name] = stack.enter_context(httpx.Client(base_url=url, timeout=args.timeout))
            info = clients[name].get("/v1/index").json()
            out["artifacts"][name] = {"path": art, "version": info.get("artifact_version")}
        part_body = np.ascontiguousarray(part, "<f4").tobytes()
        scene_body = np.ascontiguousarray(scene, "<f4").tobytes()
        scene_params = {"k": "1", "sensor_origin": ",".join(map(str, np.asarray(origin).tolist()))}
        routes = [
            ("part", "/v1/infer/part", part_body, {"k": "1"}, texts[: args.part_requests], warm_part),
            ("scene", "/v1/infer", scene_body, scene_params, texts[args.part_requests : -2], warm_scene),
        ]
        for route, path, body, params, route_texts, warm in routes:
            run_route(clients, path, body, params, [warm])  # warm-up: first-request costs
            res = run_route(clients, path, body, params, route_texts)
            out[route] = res
            if args.repeat_text:
                run_route(clients, path, body, params, [text])  # the memo now has it
                out[f"{route}_repeated_text"] = run_route(clients, path, body, params, [text] * len(route_texts))
            for key in (route, f"{route}_repeated_text"):
                if key not in out:
                    continue
                r = out[key]
                print(
                    f"{key:<22} "
                    + "  ".join(
                        f"{n}: median {r[n]['median_ms']:8.1f} p90 {r[n]['p90_ms']:8.1f} mean {r[n]['mean_ms']:8.1f} ms"
                        for n in clients
                    )
                    + f"  minilm − bow (paired median) {r['minilm_minus_bow_median_ms']:+.1f} ms  (n {r['bow']['n']})",
                    flush=True,
                )
    out["load_end"] = os.getloadavg()[0]
    print(f"# {out['cpus']} CPUs, load {out['load_start']:.2f} -> {out['load_end']:.2f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
