"""Summary, timing and DTW-MT statistics of the synthetic dataset.

python -m dme.data.synthetic                       # default config
python -m dme.data.synthetic --n-objects 15 --points 8000 --seed 1
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dme.data.synthetic import SyntheticConfig, generate


def dtw_statistics(ds, n_random: int = 3000, seed: int = 0) -> dict[str, dict[str, float]]:  # type: ignore[no-untyped-def]
    """Median and share < 10 of DTW-MT for crowd–crowd (same pair), crowd–expert and random different pairs."""
    from dme.dtw_mt import dtw_mt

    crowd_of = ds.crowd_demos_of
    expert_of = ds.expert_of
    same: list[float] = []
    vs_expert: list[float] = []
    for pid, rows in crowd_of.items():
        for a in range(len(rows)):
            vs_expert.append(dtw_mt(ds.demos[rows[a]].trajectory, ds.demos[expert_of[pid]].trajectory))
            for b in range(a + 1, len(rows)):
                same.append(dtw_mt(ds.demos[rows[a]].trajectory, ds.demos[rows[b]].trajectory))
    rng = np.random.default_rng(seed)
    crowd_rows = [i for i, d in enumerate(ds.demos) if not d.expert]
    rand: list[float] = []
    while len(rand) < n_random:
        i, j = rng.choice(crowd_rows, 2, replace=False)
        if ds.demos[i].pair_id != ds.demos[j].pair_id:
            rand.append(dtw_mt(ds.demos[i].trajectory, ds.demos[j].trajectory))

    def stats(x: list[float]) -> dict[str, float]:
        a = np.asarray(x)
        return {"n": len(a), "median": float(np.median(a)), "lt10": float(np.mean(a < 10)), "mean": float(a.mean())}

    return {"crowd_vs_crowd": stats(same), "crowd_vs_expert": stats(vs_expert), "random_pairs": stats(rand)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n-objects", type=int, default=115)
    ap.add_argument("--points", type=int, default=30000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-dtw", action="store_true")
    args = ap.parse_args()
    t0 = time.time()
    ds = generate(
        SyntheticConfig(seed=args.seed, n_objects=args.n_objects, points_per_scene=args.points), progress=True
    )
    print(f"generated in {time.time() - t0:.1f} s: {ds.summary()}")
    print("content hash", ds.content_hash)
    motions: dict[str, int] = {}
    for p in ds.pairs:
        motions[p.motion or "?"] = motions.get(p.motion or "?", 0) + 1
    print("motions", dict(sorted(motions.items())))
    if not args.no_dtw:
        for k, v in dtw_statistics(ds).items():
            print(f"DTW-MT {k}: n={v['n']} median={v['median']:.2f} <10: {100 * v['lt10']:.1f}% mean={v['mean']:.2f}")


if __name__ == "__main__":
    main()
