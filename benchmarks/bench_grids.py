"""Time the occupancy grids, dense reference vs sparse, in one run: ``python benchmarks/bench_grids.py``.

Cases: the 322-point synthetic part alone (what ``POST /v1/infer/part`` computes), a 20k-point part alone, the
20k-point part in a 300k-point scene (context cells, then + ray-traced fill; sensor 1 m away), and the service's
scene route input: the 322-point part with a 100k-point scene as context (the synthetic scene up-sampled like
``benchmarks/load_service.py``). Prints the median wall and process-CPU time of ``--repeats`` runs (after one
warm-up) of ``compact_grids_reference`` (dense 100³) and ``compact_grids`` (sparse), and their max abs difference.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import numpy as np

from dme.grids import compact_grids, compact_grids_reference, full_grid


def make_scene(n_points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    part = rng.uniform([-0.04, -0.01, -0.01], [0.04, 0.01, 0.01], (20_000, 3))
    n_rest = n_points - len(part)
    body = rng.uniform([-0.3, -0.3, 0.03], [0.3, 0.3, 0.05], (n_rest // 3, 3))
    wall = np.c_[rng.uniform(-1, 1, (n_rest // 3, 2)), np.full(n_rest // 3, 0.4)]
    table = rng.uniform([-1, -0.2, -1], [1, -0.19, 1], (n_rest - 2 * (n_rest // 3), 3))
    scene = np.concatenate([body, wall, table]).astype(np.float32)
    return part.astype(np.float32), scene, np.array([0.0, 0.0, -1.0])


def synthetic_part_in_scene(scene_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 322-point synthetic part and a ``scene_points`` up-sampled synthetic scene, both in the part frame."""
    from dme.data import load_dataset
    from dme.model.inputs import scene_context

    ds = load_dataset("synthetic", n_objects=3)
    pair = next(p for p in ds.pairs if p.part is not None)
    scene = ds.scenes[pair.object_id]
    others, origin = scene_context(scene, pair)
    assert others is not None and origin is not None and pair.part is not None
    rng = np.random.default_rng(0)
    reps = int(np.ceil(scene_points / len(others)))
    big = np.concatenate([others + rng.normal(scale=0.0015, size=others.shape) for _ in range(reps)])
    return pair.part.points, big[:scene_points].astype(np.float32), origin


def timeit(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(median wall s, median process CPU s)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=300_000, help="points of the box scene")
    ap.add_argument("--scene-points", type=int, default=100_000, help="points of the up-sampled synthetic scene")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    part, scene, origin = make_scene(args.points)
    p322, scene100k, origin322 = synthetic_part_in_scene(args.scene_points)
    print(f"# {platform.processor() or platform.machine()}, load average {os.getloadavg()[0]:.2f}")
    cases: list[tuple[str, tuple[object, ...]]] = [
        (f"part only ({len(p322)} points)", (p322,)),
        (f"part only ({len(part)} points)", (part,)),
        (f"part {len(part)} + scene {args.points} (context)", (part, scene, None)),
        (f"part {len(part)} + scene {args.points} + rays", (part, scene, origin)),
        (f"part {len(p322)} + scene {len(scene100k)} + rays", (p322, scene100k, origin322)),
    ]
    print(f"{'compact_grids case':<42} {'dense wall':>11} {'CPU':>8} {'sparse wall':>12} {'CPU':>8}  max|diff|")
    for name, a in cases:
        dw, dc = timeit(lambda a=a: compact_grids_reference(*a), args.repeats)  # type: ignore[arg-type,misc]
        sw, sc = timeit(lambda a=a: compact_grids(*a), args.repeats)  # type: ignore[arg-type,misc]
        diff = float(np.abs(compact_grids(*a) - compact_grids_reference(*a)).max())  # type: ignore[arg-type]
        print(f"{name:<42} {1e3 * dw:8.2f} ms {1e3 * dc:5.2f} ms {1e3 * sw:9.2f} ms {1e3 * sc:5.2f} ms  {diff:.1e}")
    w, c = timeit(lambda: full_grid(part, scene, origin), args.repeats)
    print(f"{'full_grid (dense 100³) part + scene + rays':<42} {1e3 * w:8.2f} ms {1e3 * c:5.2f} ms")
    print(f"# load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
