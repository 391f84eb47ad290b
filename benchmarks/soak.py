"""Soak test: a real uvicorn server under fixed concurrency for N minutes; RSS at start and end, errors, requests.

    python benchmarks/soak.py                              # 10 minutes, 8 threads, a tiny stand-in artifact
    python benchmarks/soak.py --minutes 1 --concurrency 4  # quick look
    python benchmarks/soak.py --artifact artifacts/default # the real model (no DME_MODEL_LOADER stand-in)

Each worker thread loops over a fixed mix: part inference as raw float32, part inference as JSON, a library
trajectory by id, the index summary, and one deliberately bad request (NaN point; must answer 400). A request
"fails" when it raises a transport error or its status is not the expected one. The server's resident set size
(``/proc/<pid>/status`` VmRSS via psutil) is sampled every ``--sample-s`` seconds; the summary prints RSS at the
start (after warm-up), the end, the peak, and the counts, as one JSON line at the end.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo (index_builder, service)


def server_process() -> psutil.Process:
    """The uvicorn child started by :func:`service.testing.serve_in_subprocess` (this process's newest child)."""
    children = psutil.Process().children()
    if not children:
        raise RuntimeError("no server child process found")
    return max(children, key=lambda p: p.create_time())


def worker(url: str, stop: threading.Event, counts: dict[str, int], lock: threading.Lock, seed: int) -> None:
    rng = np.random.default_rng(seed)
    with httpx.Client(base_url=url, timeout=30.0) as c:
        i = 0
        while not stop.is_set():
            pts = rng.normal(scale=0.03, size=(int(rng.integers(50, 2000)), 3)).astype("<f4")
            kind = i % 5
            i += 1
            try:
                if kind == 0:
                    r = c.post(
                        "/v1/infer/part",
                        content=pts.tobytes(),
                        params={"instruction": "pull the handle", "k": "3"},
                        headers={"Content-Type": "application/octet-stream"},
                    )
                    ok = r.status_code == 200 and len(r.json()["trajectories"]) == 3
                elif kind == 1:
                    r = c.post("/v1/infer/part", json={"points": pts[:200].tolist(), "instruction": "push it", "k": 2})
                    ok = r.status_code == 200
                elif kind == 2:
                    r = c.get(f"/v1/trajectories/{int(rng.integers(0, 24))}")
                    ok = r.status_code == 200
                elif kind == 3:
                    r = c.get("/v1/index")
                    ok = r.status_code == 200
                else:
                    bad = pts.copy()
                    bad[0, 0] = np.nan
                    r = c.post(
                        "/v1/infer/part",
                        content=bad.tobytes(),
                        params={"instruction": "pull"},
                        headers={"Content-Type": "application/octet-stream"},
                    )
                    ok = r.status_code == 400
            except httpx.HTTPError:
                ok = False
            with lock:
                counts["requests"] += 1
                if not ok:
                    counts["errors"] += 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--concurrency", type=int, default=8)
    ap.add_argument("--artifact", default=None, help="artifact dir (default: build a tiny stand-in artifact)")
    ap.add_argument("--sample-s", type=float, default=30.0, help="RSS sampling period (progress line each)")
    ap.add_argument("--warmup-s", type=float, default=5.0)
    args = ap.parse_args()

    from index_builder.testing import LINEAR_LOADER, build_tiny_artifact
    from service.testing import serve_in_subprocess

    with tempfile.TemporaryDirectory() as tmp:
        env = {}
        if args.artifact is None:
            artifact = Path(tmp) / "art"
            build_tiny_artifact(artifact)
            env["DME_MODEL_LOADER"] = LINEAR_LOADER
        else:
            artifact = Path(args.artifact)
        with serve_in_subprocess(artifact, env, ready_timeout_s=300) as url:
            proc = server_process()
            counts = {"requests": 0, "errors": 0}
            lock = threading.Lock()
            stop = threading.Event()
            threads = [
                threading.Thread(target=worker, args=(url, stop, counts, lock, s), daemon=True)
                for s in range(args.concurrency)
            ]
            for t in threads:
                t.start()
            time.sleep(args.warmup_s)
            rss_start = proc.memory_info().rss
            with lock:
                base = dict(counts)
            t0 = time.monotonic()
            end = t0 + args.minutes * 60
            peak = rss_start
            samples = [(0.0, rss_start)]
            while (now := time.monotonic()) < end:
                time.sleep(min(args.sample_s, max(0.0, end - now)))
                rss = proc.memory_info().rss
                peak = max(peak, rss)
                samples.append((time.monotonic() - t0, rss))
                with lock:
                    done, errs = counts["requests"] - base["requests"], counts["errors"] - base["errors"]
                print(
                    f"soak {time.monotonic() - t0:6.0f} s  requests {done:>8}  errors {errs}  "
                    f"rss {rss / 2**20:7.1f} MiB",
                    flush=True,
                )
            stop.set()
            for t in threads:
                t.join(60)
            rss_end = proc.memory_info().rss
            elapsed = time.monotonic() - t0
            with lock:
                served, errors = counts["requests"] - base["requests"], counts["errors"] - base["errors"]
    summary = {
        "minutes": args.minutes,
        "concurrency": args.concurrency,
        "requests": served,
        "errors": errors,
        "rps": round(served / elapsed, 1),
        "rss_start_mib": round(rss_start / 2**20, 1),
        "rss_end_mib": round(rss_end / 2**20, 1),
        "rss_peak_mib": round(peak / 2**20, 1),
        "rss_samples_mib": [round(r / 2**20, 1) for _, r in samples],
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
