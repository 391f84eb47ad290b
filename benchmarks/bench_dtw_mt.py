"""Benchmark of the all-pairs DTW-MT matrix over the data pack's 1,222 demos vs the slow pure-Python reference.

Run: ``python benchmarks/bench_dtw_mt.py [--runs 3] [--ref-pairs 100] [--pack ../shared/data/robobarista-derived]``

Prints the numba first-call time (JIT compile, or load from numba's on-disk cache: both are reported), the
median wall time of ``dtw_mt_matrix`` (cache disabled, interpolation included), pairs/s, and the reference's
time on a random sample of pairs extrapolated to all pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from dme.data.types import Trajectory
from dme.dtw_mt import _dtw_pair, _dtw_pairs, dtw_mt_matrix, dtw_mt_reference
from dme.trajectory import interpolate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--pack", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data" / "robobarista-derived"
    )
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--ref-pairs", type=int, default=100)
    args = ap.parse_args()

    with open(args.pack / "demos.jsonl") as f:
        trajs = [Trajectory.from_waypoints(json.loads(line)["waypoints"]) for line in f]
    n = len(trajs)
    pairs = n * (n - 1) // 2
    print(
        f"{n} trajectories, {pairs:,} pairs, numba threads {numba.get_num_threads()} ({numba.config.THREADING_LAYER})"
    )

    with tempfile.TemporaryDirectory() as numba_cache:  # a truly cold compile: empty numba cache, fresh process
        code = (
            "import time, numpy as np; from dme.data.types import Trajectory; from dme.dtw_mt import dtw_mt_matrix\n"
            "t = [Trajectory(np.zeros(2, np.int8), np.zeros((2, 3)) + k / 100, np.tile([0., 0, 0, 1], (2, 1)))"
            " for k in range(3)]\n"
            "t0 = time.perf_counter(); dtw_mt_matrix(t, use_cache=False, progress=False)\n"
            "print(time.perf_counter() - t0)"
        )
        env = {**os.environ, "NUMBA_CACHE_DIR": numba_cache}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        print(f"numba cold compile (empty NUMBA_CACHE_DIR, fresh process): {float(out.stdout.split()[-1]):.2f} s")

    t0 = time.perf_counter()
    dtw_mt_matrix(trajs[:3], use_cache=False, progress=False)
    first = time.perf_counter() - t0
    hits = sum(_dtw_pairs.stats.cache_hits.values()) + sum(_dtw_pair.stats.cache_hits.values())
    misses = sum(_dtw_pairs.stats.cache_misses.values()) + sum(_dtw_pair.stats.cache_misses.values())
    how = "loaded from numba's on-disk cache" if hits and not misses else "JIT compile"
    print(f"numba first call in this process: {first:.2f} s ({how}; cache hits {hits}, misses {misses})")

    t0 = time.perf_counter()
    inter = [interpolate(t) for t in trajs]
    t_interp = time.perf_counter() - t0
    lengths = np.array([len(t) for t in inter])
    print(
        f"interpolation of {n}: {t_interp:.2f} s "
        f"(lengths min/median/max {lengths.min()}/{np.median(lengths):g}/{lengths.max()})"
    )

    times, cpu = [], []
    for r in range(args.runs):
        t0, c0 = time.perf_counter(), time.process_time()
        M = dtw_mt_matrix(trajs, use_cache=False, progress=False)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        print(f"  run {r + 1}: wall {times[-1]:.2f} s, process CPU {cpu[-1]:.2f} s, load avg {os.getloadavg()[0]:.1f}")
    med = statistics.median(times)
    print(f"dtw_mt_matrix (incl. interpolation): median {med:.2f} s over {args.runs} runs, {pairs / med:,.0f} pairs/s")
    print(f"  median process CPU {statistics.median(cpu):.2f} s (idle cores: wall ≈ CPU / threads)")
    print(f"  matrix checksum {M.sum():.6f}, median off-diagonal {np.median(M[np.triu_indices(n, 1)]):.3f}")

    rng = random.Random(0)
    sample = [tuple(rng.sample(range(n), 2)) for _ in range(args.ref_pairs)]
    ref_times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        for i, j in sample:
            dtw_mt_reference(inter[i], inter[j], interpolated=True)
        ref_times.append(time.perf_counter() - t0)
    per_pair = statistics.median(ref_times) / len(sample)
    print(
        f"reference (pure Python, interpolated inputs): {per_pair * 1e3:.2f} ms/pair on {len(sample)} random pairs "
        f"(median of {args.runs}), {1 / per_pair:,.0f} pairs/s, extrapolated all pairs {per_pair * pairs / 3600:.2f} h"
    )
    print(f"speed-up {per_pair * pairs / med:,.0f}x")


if __name__ == "__main__":
    main()
