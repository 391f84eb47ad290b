"""Time the occupancy grids for a 300k-point scene: ``python benchmarks/bench_grids.py [--points 300000]``.

A synthetic scene: a 20k-point part (a box-shaped handle) at the part-frame origin, a wall and a table of
background points and an appliance body; the sensor 1 m away. Times ``full_grid`` with and without the scene
and ``compact_grids`` (median of ``--repeats`` runs, after one warm-up).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from dme.grids import compact_grids, full_grid


def make_scene(n_points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    part = rng.uniform([-0.04, -0.01, -0.01], [0.04, 0.01, 0.01], (20_000, 3))
    n_rest = n_points - len(part)
    body = rng.uniform([-0.3, -0.3, 0.03], [0.3, 0.3, 0.05], (n_rest // 3, 3))
    wall = np.c_[rng.uniform(-1, 1, (n_rest // 3, 2)), np.full(n_rest // 3, 0.4)]
    table = rng.uniform([-1, -0.2, -1], [1, -0.19, 1], (n_rest - 2 * (n_rest // 3), 3))
    scene = np.concatenate([body, wall, table]).astype(np.float32)
    return part.astype(np.float32), scene, np.array([0.0, 0.0, -1.0])


def timeit(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=300_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    part, scene, origin = make_scene(args.points)
    print(f"# {platform.processor() or platform.machine()}, {args.points} points (part {len(part)})")
    print(f"full_grid(part only):                {1e3 * timeit(lambda: full_grid(part), args.repeats):8.1f} ms")
    t = timeit(lambda: full_grid(part, scene, None), args.repeats)
    print(f"full_grid(part + scene):             {1e3 * t:8.1f} ms")
    t = timeit(lambda: full_grid(part, scene, origin), args.repeats)
    print(f"full_grid(part + scene + ray fill):  {1e3 * t:8.1f} ms")
    t = timeit(lambda: compact_grids(part, scene, origin), args.repeats)
    print(f"compact_grids(part + scene + rays):  {1e3 * t:8.1f} ms")


if __name__ == "__main__":
    main()
