"""Time segmentation + ranking per stage for scenes of 50k, 100k and 300k points.

    PYTHONPATH=. python benchmarks/bench_segmentation.py [--points 50000 100000 300000] [--repeats 5] [--scenes 3]

Scenes: the synthetic generator's appliances rendered with ``points_per_scene`` = N (sensor 0.8–1.5 m away, noise,
quantisation, wall and table). Ranking uses a segment database built from 20 other synthetic objects (30k-point
scenes). Stages: downsample, planes (RANSAC), normals (two radii per parameter set), DoN, clustering, completion
(+ size filter + de-duplication), frames, ranking (grids of all candidates + ψ for one instruction). Reported: the
median over ``--repeats`` runs × ``--scenes`` scenes of each stage and of the total (wall clock, and the process's
CPU time, summed over its threads — less sensitive to other load on a shared machine), after one warm-up run. Threads
are pinned to 2 (Open3D and OpenMP).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "2")

import numpy as np

from dme.data.synthetic import SyntheticConfig, generate
from dme.segmentation.candidates import SegmentationConfig, generate_candidates
from dme.segmentation.scoring import score_candidates
from dme.segmentation.training_segments import build_segment_database

STAGES = ("downsample", "planes", "normals", "don", "clustering", "completion", "region_grow", "frames", "ranking")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[50_000, 100_000, 300_000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scenes", type=int, default=3)
    args = ap.parse_args()
    cfg = SegmentationConfig()
    t0 = time.perf_counter()
    train = generate(SyntheticConfig(n_objects=20, seed=7))
    db = build_segment_database(train, train.objects, seg_config=cfg, progress=False)
    print(
        f"segment database: {len(db)} segments, {db.nbytes / 1e6:.1f} MB in memory ({time.perf_counter() - t0:.0f} s)"
    )
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; load {os.getloadavg()}")
    print(f"scenes of seed 11, {args.scenes} per size; database from 20 objects of seed 7")
    header = "| points | " + " | ".join(STAGES) + " | total (wall) | CPU time | candidates |"
    lines = [header, "|" + "---|" * (len(STAGES) + 4)]
    for n in args.points:
        ds = generate(SyntheticConfig(n_objects=args.scenes, seed=11, points_per_scene=n))
        per_stage: dict[str, list[float]] = {s: [] for s in STAGES}
        totals: list[float] = []
        cpu: list[float] = []
        n_cands: list[int] = []
        for scene in ds.scenes.values():
            pair = next(p for p in ds.pairs if p.object_id == scene.object_id)
            for rep in range(args.repeats + 1):
                timings: dict[str, float] = {}
                cpu0 = time.process_time()
                start = time.perf_counter()
                result = generate_candidates(scene.points, scene.sensor_origin, cfg, timings)
                t_rank = time.perf_counter()
                score_candidates(scene.points, result.candidates, pair.instruction.tokens, db, scene.sensor_origin)
                end = time.perf_counter()
                cpu1 = time.process_time()
                timings["ranking"] = end - t_rank
                if rep == 0:
                    continue  # warm-up
                for s in STAGES:
                    per_stage[s].append(timings.get(s, 0.0))
                totals.append(end - start)
                cpu.append(cpu1 - cpu0)
                n_cands.append(len(result.candidates))
        cells = [f"{1000 * np.median(per_stage[s]):.0f}" for s in STAGES]
        lines.append(f"| {n // 1000}k | " + " | ".join(cells) + f" | **{1000 * np.median(totals):.0f}** | "
                     f"{1000 * np.median(cpu):.0f} | {np.mean(n_cands):.0f} |")  # fmt: skip
        print(lines[-1], flush=True)
    print("\nms, median over", args.repeats, "runs ×", args.scenes, "scenes; load after:", os.getloadavg(), "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
