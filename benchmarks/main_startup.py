"""How long the main job takes from start to serving: ``bash scripts/serve_default.sh`` (what ``scripts/main.sh``
runs after set-up) on a fresh state — no artifact, an empty ``DME_CACHE_DIR`` and an empty numba cache, as on a
fresh clone — until ``/readyz`` answers 200 (issue 17's target: 60 s on the 2-core box).

    python benchmarks/main_startup.py                                 # this checkout, 3 runs
    python benchmarks/main_startup.py --repo /tmp/main --runs 3       # another checkout (e.g. the current main)

Each run builds the artifact from the shipped checkpoint into a temporary directory and starts the service on a
free port; the build's own log lines give the split (DTW-MT matrix, the whole build). Several ``--repo`` are run
alternately, so load from other jobs falls on all alike.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from service.testing import free_port, stop_process

REPO = Path(__file__).resolve().parents[1]


def one_run(repo: Path, python: str, timeout_s: float) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="dme-startup-") as tmp:
        port = free_port()
        env = {
            **os.environ,
            "PYTHON": python,
            "DME_ARTIFACT": str(Path(tmp) / "artifact"),
            "DME_CACHE_DIR": str(Path(tmp) / "cache"),
            "NUMBA_CACHE_DIR": str(Path(tmp) / "numba"),
            "DME_HOST": "127.0.0.1",
            "DME_PORT": str(port),
            "DME_LOG_LEVEL": "warning",
        }
        log_path = Path(tmp) / "log.txt"
        t0 = time.perf_counter()
        with open(log_path, "w") as log:
            proc = subprocess.Popen(["bash", "scripts/serve_default.sh"], cwd=repo, env=env, stdout=log, stderr=log)
        try:
            ready = None
            while time.perf_counter() - t0 < timeout_s:
                if proc.poll() is not None:
                    raise RuntimeError(f"{repo}: serve_default.sh exited {proc.returncode}:\n{log_path.read_text()}")
                with contextlib.suppress(httpx.TransportError):
                    if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                        ready = time.perf_counter() - t0
                        break
                time.sleep(0.2)
            if ready is None:
                raise RuntimeError(f"{repo}: not ready within {timeout_s} s")
        finally:
            stop_process(proc, 30)
        text = log_path.read_text()
    out = {"ready_s": ready}
    for key, pattern in (("dtw_s", r"DTW-MT matrix \S+ in ([\d.]+) s"), ("build_s", r"trajectories, ([\d.]+) s\)")):
        m = re.search(pattern, text)
        if m:
            out[key] = float(m.group(1))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repo", action="append", default=[], help="checkout to run (default: this one); repeatable")
    ap.add_argument("--python", default=str(REPO / ".venv" / "bin" / "python"), help="the environment to run with")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=600.0)
    args = ap.parse_args()
    repos = [Path(r).resolve() for r in args.repo] or [REPO]
    results: dict[Path, list[dict[str, float]]] = {r: [] for r in repos}
    for n in range(args.runs):
        for repo in repos if n % 2 == 0 else repos[::-1]:
            r = one_run(repo, args.python, args.timeout)
            results[repo].append(r)
            split = ", ".join(f"{k} {v:.1f}" for k, v in r.items())
            print(f"run {n + 1} {repo}: {split}", file=sys.stderr, flush=True)
    for repo, rs in results.items():
        med = {k: float(np.median([r[k] for r in rs if k in r])) for k in rs[0]}
        runs = " / ".join(f"{r['ready_s']:.1f}" for r in rs)
        print(
            f"{repo}: ready {runs} s (median {med['ready_s']:.1f}); "
            + ", ".join(f"median {k} {v:.1f}" for k, v in med.items() if k != "ready_s")
        )
    print(f"# {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
