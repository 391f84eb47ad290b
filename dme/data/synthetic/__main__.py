"""Summary, timing and DTW-MT statistics of the synthetic dataset.

python -m dme.data.synthetic                       # default config
python -m dme.data.synthetic --n-objects 15 --points 8000 --seed 1
python -m dme.data.synthetic --world household --no-dtw   # the household world: timing, motions and kinds
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dme.data.synthetic import WORLDS, SyntheticConfig, generate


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


def _occupancy(points: np.ndarray) -> np.ndarray:
    h, _ = np.histogramdd(points, bins=10, range=[(-0.125, 0.125)] * 3)
    v = h.ravel()
    return v / (np.linalg.norm(v) + 1e-9)


def neighbour_baselines(ds, seed: int = 0) -> dict[str, dict[str, float]]:  # type: ignore[no-untyped-def]
    """Object-fold cross-validation: transfer the expert trajectory of the nearest training pair by bag-of-words
    cosine ('lang'), by 10³ occupancy cosine of the part cloud ('shape'), by their sum ('both'), or at random;
    scored by DTW-MT against the test pair's expert (mean, share < 10)."""
    from dme.dtw_mt import dtw_mt
    from dme.language import Vocabulary

    expert = {pid: ds.demos[i].trajectory for pid, i in ds.expert_of.items()}
    vals: dict[str, list[float]] = {"chance": [], "lang": [], "shape": [], "both": []}
    rng = np.random.default_rng(seed)
    for fold in ds.fold_numbers:
        test = [p for p in ds.pairs if ds.folds[p.object_id] == fold]
        train = [p for p in ds.pairs if ds.folds[p.object_id] != fold]
        voc = Vocabulary.build([p.instruction.tokens for p in train])
        L = np.stack([voc.bag_of_words(p.instruction.tokens) for p in train])
        L /= np.linalg.norm(L, axis=1, keepdims=True) + 1e-9
        G = np.stack([_occupancy(p.part.points) for p in train])
        for p in test:
            lv = voc.bag_of_words(p.instruction.tokens)
            sl, sg = L @ (lv / (np.linalg.norm(lv) + 1e-9)), G @ _occupancy(p.part.points)
            for name, score in (("lang", sl), ("shape", sg), ("both", sl + sg), ("chance", rng.random(len(train)))):
                j = int(np.argmax(score))
                vals[name].append(dtw_mt(expert[train[j].pair_id], expert[p.pair_id]))
    return {k: {"mean": float(np.mean(v)), "lt10": float(np.mean(np.asarray(v) < 10))} for k, v in vals.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n-objects", type=int, default=115)
    ap.add_argument("--points", type=int, default=30000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--world", choices=WORLDS, default="robobarista")
    ap.add_argument("--no-dtw", action="store_true")
    ap.add_argument("--baselines", action="store_true")
    args = ap.parse_args()
    t0 = time.time()
    ds = generate(
        SyntheticConfig(seed=args.seed, n_objects=args.n_objects, points_per_scene=args.points, world=args.world),
        progress=True,
    )
    print(f"generated in {time.time() - t0:.1f} s: {ds.summary()}")
    print("content hash", ds.content_hash)
    motions: dict[str, int] = {}
    for p in ds.pairs:
        motions[p.motion or "?"] = motions.get(p.motion or "?", 0) + 1
    print("motions", dict(sorted(motions.items())))
    kinds: dict[str, int] = {}
    for k in ds.extras["motion_kinds"].values():
        kinds[str(k)] = kinds.get(str(k), 0) + 1
    print("motion kinds", dict(sorted(kinds.items())))
    bg = [float(np.mean(s.labels == -2)) for s in ds.scenes.values()]
    print(
        f"background share of the scene points: median {np.median(bg):.2f}, 5-95 % {np.percentile(bg, 5):.2f}-"
        f"{np.percentile(bg, 95):.2f}"
    )
    if not args.no_dtw:
        for k, v in dtw_statistics(ds).items():
            print(f"DTW-MT {k}: n={v['n']} median={v['median']:.2f} <10: {100 * v['lt10']:.1f}% mean={v['mean']:.2f}")
    if args.baselines:
        for k, v in neighbour_baselines(ds).items():
            print(f"nearest-neighbour transfer by {k}: mean DTW-MT {v['mean']:.2f}, <10: {100 * v['lt10']:.1f}%")


if __name__ == "__main__":
    main()
