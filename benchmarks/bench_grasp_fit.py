"""Time the grasp fit (:func:`dme.geometry.grasp_fit.fit_to_part`) per retrieved trajectory, against the plain map.

    PYTHONPATH=. python benchmarks/bench_grasp_fit.py [--artifact artifacts/default] [--rows 300] [--points 3000]

Each of ``--rows`` library trajectories (an even sample of the artifact's library, the served 15-waypoint ones) is
fitted to a segment of ``--points`` points (a 6 cm knob-sized cloud, part frame) and, as the baseline in the same
run, only mapped into a scene frame (:func:`dme.trajectory.transform`, what every answer does anyway). Reported:
the median and the 95th percentile of each (wall clock, one thread), and how many trajectories the fit changed (a
turn aligned or lowered).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dme.geometry.grasp_fit import fit_to_part
from dme.trajectory import transform
from index_builder.library import Library


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--artifact", default="artifacts/default")
    ap.add_argument("--rows", type=int, default=300)
    ap.add_argument("--points", type=int, default=3000)
    args = ap.parse_args()
    lib = Library.load(Path(args.artifact))  # the library alone: no model, no index
    rows = np.linspace(0, len(lib) - 1, min(args.rows, len(lib))).astype(int)
    rng = np.random.default_rng(0)
    segment = rng.uniform([-0.03, -0.03, 0.0], [0.03, 0.03, 0.05], (args.points, 3))
    frame = np.eye(4)
    frame[:3, 3] = (0.3, -0.5, 0.9)
    fit_ms, map_ms, changed = [], [], 0
    for r in rows:
        traj = lib.normalized_trajectory(int(r))
        t0 = time.perf_counter()
        _, info = fit_to_part(traj, segment)
        t1 = time.perf_counter()
        transform(traj, frame)
        t2 = time.perf_counter()
        fit_ms.append((t1 - t0) * 1e3)
        map_ms.append((t2 - t1) * 1e3)
        changed += info.changed
    for name, v in (("grasp fit", fit_ms), ("map only (baseline)", map_ms)):
        print(f"{name:>20}: median {np.median(v):.3f} ms, p95 {np.percentile(v, 95):.3f} ms over {len(v)} trajectories")
    print(f"{'changed':>20}: {changed} of {len(rows)} (a turn aligned or lowered), segment of {args.points} points")


if __name__ == "__main__":
    main()
