"""Where methods win and lose: test-pair accuracy by how new the pair's instruction and part are to the training
side of its fold. Reads the ``report.json`` of finished ``dme evaluate`` runs (no training, no test-fold choices).

    python benchmarks/novelty_breakdown.py --dataset robobarista-derived runs/s4/pack-mbr --out runs/novelty-pack.png
    python benchmarks/novelty_breakdown.py --dataset synthetic runs/s4/synthetic-mbr --method dme+mbr --method lang-nn
    python benchmarks/novelty_breakdown.py runs/s4/pack-mbr runs/s4/pack-mbr-seed{1,2,3,4}     # 5 seeds pooled

Per test pair, on its fold's split (rebuilt from the report's protocol):

* language novelty: the largest cosine similarity between its bag of words and any training pair's (vocabulary of
  the training side, as the baselines build it); 1.0 = the same words as some training instruction;
* part novelty: the same for the coarse 10³ grid.

Runs of several protocol seeds (``dme evaluate --seed N``) are pooled: each seed's pairs on that seed's splits.
Pairs are bucketed by the language similarity (``--edges``) and, separately, by the part similarity (its quartiles:
grid cosines crowd into a narrow band); per bucket it prints the pair count and each method's accuracy pooled over
the bucket's pairs (DTW-MT < 10 to the report's target). The PNG draws both.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from dme.data import load_dataset
from dme.data.dataset import Dataset
from dme.evaluation.protocol import FoldSplit, ProtocolConfig, dataset_dtw_matrix, make_splits
from dme.evaluation.run import ACCURACY_THRESHOLD, EvaluationResult, merge_results
from dme.features import bag_of_words, coarse_grids, training_vocabulary

DEFAULT_METHODS = ("lang-nn", "grid-nn", "lang-grid-nn", "lang-grid-nn+mbr", "dme", "dme+mbr")
DEFAULT_EDGES = (0.5, 0.8, 0.999)


def _unit(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, np.float64)
    n = np.linalg.norm(a, axis=1, keepdims=True)
    return np.divide(a, n, out=np.zeros_like(a), where=n > 0)


def nearest_training_similarity(ds: Dataset, split: FoldSplit) -> dict[int, tuple[float, float]]:
    """test pair id → (max language cosine, max grid cosine) to the split's training pairs."""
    vocab = training_vocabulary(ds, split.train_pairs)
    lang = _unit(bag_of_words(ds, vocab, split.test_pairs)) @ _unit(bag_of_words(ds, vocab, split.train_pairs)).T
    grid = _unit(coarse_grids(ds, split.test_pairs)) @ _unit(coarse_grids(ds, split.train_pairs)).T
    return {p: (float(lang[i].max()), float(grid[i].max())) for i, p in enumerate(split.test_pairs)}


def _pooled(success: dict[tuple[int, int], bool], keys: list[tuple[int, int]]) -> float:
    return 100.0 * float(np.mean([success[k] for k in keys])) if keys else float("nan")


def bucket_names(edges: tuple[float, ...]) -> list[str]:
    bounds = [0.0, *edges, 1.0]
    return [
        f"[{lo:g}, {hi:g})" if i < len(edges) else f"≥ {lo:g}" for i, (lo, hi) in enumerate(itertools.pairwise(bounds))
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="output directories of `dme evaluate` (merged like `dme report`)")
    ap.add_argument("--dataset", default="robobarista-derived")
    ap.add_argument(
        "--method", action="append", help=f"rows to break down (default: those of {DEFAULT_METHODS} present)"
    )
    ap.add_argument("--edges", type=float, nargs="+", default=list(DEFAULT_EDGES), help="similarity bucket edges")
    ap.add_argument("--out", default=None, help="PNG path (default: none)")
    args = ap.parse_args()

    reports = [EvaluationResult.from_json(json.loads((Path(d) / "report.json").read_text())) for d in args.runs]
    by_seed: dict[int, list[EvaluationResult]] = {}
    for r in reports:  # runs of one protocol seed merge like `dme report`; seeds are pooled pair by pair
        by_seed.setdefault(int(r.protocol.get("seed", 0)), []).append(r)
    results = {seed: merge_results(rs) for seed, rs in sorted(by_seed.items())}
    methods = [m for m in (args.method or DEFAULT_METHODS) if all(m in r.methods for r in results.values())]
    if not methods:
        raise SystemExit(f"none of the methods is in every seed's runs ({', '.join(results[min(results)].methods)})")
    ds = load_dataset(args.dataset)
    dtw = dataset_dtw_matrix(ds, progress=False)
    sim: dict[tuple[int, int, int], tuple[float, float]] = {}
    success: dict[str, dict[tuple[int, int, int], bool]] = {m: {} for m in methods}
    for seed, result in results.items():
        if ds.content_hash != result.content_hash:
            raise SystemExit(f"the runs are on other data ({result.content_hash[:12]}) than {args.dataset}")
        proto = {k: v for k, v in result.protocol.items() if k in ProtocolConfig.__dataclass_fields__}
        proto["folds"] = tuple(proto["folds"]) if proto.get("folds") else None
        for s in make_splits(ds, ProtocolConfig(**proto), dtw):
            sim.update({(seed, s.fold, p): v for p, v in nearest_training_similarity(ds, s).items()})
        for m in methods:
            for p in result.methods[m].predictions:
                success[m][(seed, p["fold"], p["pair_id"])] = p["dtw_mt"] < ACCURACY_THRESHOLD
    edges = tuple(sorted(args.edges))
    keys = sorted(set.intersection(*(set(v) for v in success.values())))
    tables: dict[str, tuple[list[str], np.ndarray, dict[str, list[float]]]] = {}
    for which, col in (("language", 0), ("part (coarse grid)", 1)):
        values = np.array([sim[k][col] for k in keys])
        # language: fixed edges (1.0 = the words of some training instruction); grids: quartiles (their cosines
        # crowd into a narrow band, differently per dataset)
        cuts = edges if col == 0 else tuple(np.round(np.quantile(values, [0.25, 0.5, 0.75]), 4))
        names = bucket_names(cuts)
        b = np.digitize(values, cuts)
        counts = np.bincount(b, minlength=len(names))
        acc = {
            m: [_pooled(success[m], [k for k, bk in zip(keys, b, strict=True) if bk == i]) for i in range(len(names))]
            for m in methods
        }
        tables[which] = (names, counts, acc)
        print(
            f"\n{args.dataset}: accuracy (%) by the test pair's {which} similarity to the nearest training pair "
            f"(seeds {', '.join(map(str, results))}: each pair once per seed)\n"
        )
        print("| bucket | pairs | " + " | ".join(methods) + " |")
        print("|---|---|" + "---|" * len(methods))
        for i, n in enumerate(names):
            print(f"| {n} | {counts[i]} | " + " | ".join(f"{acc[m][i]:.1f}" for m in methods) + " |")
        print(
            f"| all (pooled) | {len(keys)} | " + " | ".join(f"{_pooled(success[m], keys):.1f}" for m in methods) + " |"
        )
    lang = np.array([sim[k][0] for k in keys])
    print(
        f"\nlanguage similarity to the nearest training pair: median {np.median(lang):.3f}, "
        f"share ≥ 0.999: {100 * np.mean(lang >= 0.999):.1f} %"
    )
    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
        width = 0.8 / len(methods)
        for ax, (which, (names, counts, acc)) in zip(axes, tables.items(), strict=True):
            x = np.arange(len(names))
            for j, m in enumerate(methods):
                ax.bar(
                    x + (j - (len(methods) - 1) / 2) * width,
                    acc[m],
                    width,
                    label=m,
                    hatch="//" if "+mbr" in m else None,
                )
            ax.set_xticks(x, [f"{n}\n{c} pairs" for n, c in zip(names, counts, strict=True)])
            ax.set_xlabel(f"{which}: cosine similarity to the nearest training pair")
            ax.grid(axis="y", alpha=0.3)
        axes[0].set_ylabel(f"accuracy (% of test pairs with DTW-MT < {ACCURACY_THRESHOLD:g})")
        axes[1].legend(fontsize=8, loc="upper left")
        seeds = ", ".join(map(str, results))
        fig.suptitle(f"{args.dataset}: accuracy by novelty of the test pair (seeds {seeds}, pooled)", fontsize=10)
        fig.tight_layout()
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.out, dpi=110)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
