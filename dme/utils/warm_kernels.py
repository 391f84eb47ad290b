"""Compile the numba kernels into numba's on-disk cache before their first use: the occupancy-grid kernels the
service needs for every request, the LZF decompressor of binary-compressed PCD bodies and the DTW-MT all-pairs
kernel of ``dme build-index``. On a fresh clone they compile in ~12 s (cached: ~1 s), so ``scripts/serve_default.sh``
runs this in a process of its own beside the build (whose first steps, loading the checkpoint and generating the
dataset, use one core), and the build and the service then load the kernels from the cache.

    python -m dme.utils.warm_kernels
"""

from __future__ import annotations

import sys
import time

import numpy as np


def warm_grid_kernels() -> None:
    """Compile (or load from numba's cache) the kernels of :func:`dme.grids.compact_grids` (spreading, block sums,
    ray-traced fill) and the LZF decompressor before the first request needs them (0.1–1 s cached, a few seconds
    cold)."""
    from dme.geometry.pointcloud_io import lzf_decompress
    from dme.grids import compact_grids

    rng = np.random.default_rng(0)
    compact_grids(rng.normal(0, 0.01, (50, 3)), rng.uniform(-0.2, 0.2, (2000, 3)), np.array([0.0, 0.0, -1.0]))
    lzf_decompress(b"\x00a", 1)  # PCD binary_compressed bodies (numba, cached like the grid kernels)


def warm_dtw_kernel() -> None:
    """Compile (or load) the all-pairs DTW-MT kernel of :func:`dme.dtw_mt.dtw_mt_matrix` on three small paths."""
    from dme.data.types import Trajectory
    from dme.dtw_mt import dtw_mt_matrix

    rng = np.random.default_rng(0)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (4, 1))
    trajs = [Trajectory(np.array([0, 0, 1, 1], np.int8), rng.normal(0, 0.05, (4, 3)), quat) for _ in range(3)]
    dtw_mt_matrix(trajs, progress=False, use_cache=False)


def main() -> int:
    for name, warm in (("grid kernels", warm_grid_kernels), ("DTW-MT kernel", warm_dtw_kernel)):
        t0 = time.perf_counter()
        warm()
        print(f"warm_kernels: {name} ready in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
