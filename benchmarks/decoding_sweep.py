"""Choose the decoding (argmax, or consensus MBR at a temperature) on validation only: each method is fitted once
per fold and its validation scores are decoded every way; the test folds are never scored.

    python benchmarks/decoding_sweep.py --val-fraction 0.1 dme lang-grid-nn lang-nn
    python benchmarks/decoding_sweep.py --dataset synthetic --temperature 0.1 --temperature 0.25 "dme seed=1"

A setting is ``METHOD [key=JSON ...]`` as in benchmarks/validation_sweep.py (trained DME variants or the NN
baselines). Prints, per setting, the validation accuracy (DTW-MT < 10 to the target) per fold and pooled over all
validation pairs, and the mean DTW-MT, for argmax and for MBR at each temperature. The DME variants are early-stopped
on the same validation pairs with argmax (their argmax row is optimistic); the NN baselines use no validation, and
their "argmax" is the first pool demo of the most similar pair (their own ``predict`` takes that pair's medoid).
"""

from __future__ import annotations

import argparse

import numpy as np

from dme.data import load_dataset
from dme.evaluation.baselines import BASELINES, make_baseline
from dme.evaluation.decoding import decode
from dme.evaluation.protocol import ProtocolConfig, dataset_dtw_matrix, make_splits
from dme.model.method import make_method
from dme.utils.cli_args import parse_method_spec

DEFAULT_TEMPERATURES = (0.1, 0.25, 0.5, 1.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("settings", nargs="+", help='"METHOD key=value ..."')
    ap.add_argument("--dataset", default="robobarista-derived")
    ap.add_argument("--val-fraction", type=float, default=0.1, help="share of each fold's training objects")
    ap.add_argument("--seed", type=int, default=0, help="protocol seed (splits)")
    ap.add_argument("--temperature", type=float, action="append", help=f"MBR T (default {DEFAULT_TEMPERATURES})")
    args = ap.parse_args()
    temperatures = tuple(args.temperature or DEFAULT_TEMPERATURES)
    decodings = [("argmax", 1.0)] + [("mbr", t) for t in temperatures]

    ds = load_dataset(args.dataset)
    dtw = dataset_dtw_matrix(ds, progress=False)
    splits = make_splits(ds, ProtocolConfig(seed=args.seed, val_fraction=args.val_fraction), dtw)
    for spec in args.settings:
        name, overrides = parse_method_spec(spec, "setting")
        dist: dict[tuple[str, float], list[np.ndarray]] = {d: [] for d in decodings}
        for split in splits:
            if name in BASELINES:
                method = make_baseline(name, seed=args.seed)
            else:
                method = make_method(name, progress=False, **overrides)
            method.fit(split)
            scores = method.scores(split, split.val_pairs)  # type: ignore[union-attr]
            pool = np.asarray(split.pool, np.int64)
            pool_dtw = dtw[np.ix_(pool, pool)]
            for d in decodings:
                picks = pool[decode(scores, pool_dtw, d[0], d[1])]
                dist[d].append(dtw[np.asarray(split.val_targets, np.int64), picks])
            print(f"{spec}: fold {split.fold} done ({len(split.val_pairs)} validation pairs)", flush=True)
        for (kind, t), per_fold in dist.items():
            label = "argmax" if kind == "argmax" else f"mbr T={t:g}"
            folds = " ".join(f"{100 * float(np.mean(d < 10)):.0f}" for d in per_fold)
            pooled = np.concatenate(per_fold)
            acc = 100 * float(np.mean(pooled < 10))
            print(f"RESULT {spec} | {label:10s} | val accuracy per fold {folds} | pooled {acc:.1f} % "
                  f"| DTW-MT {float(pooled.mean()):.2f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
