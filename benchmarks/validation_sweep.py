"""Compare training settings on validation only: each setting on every fold, scored on a share of that fold's
*training* objects (the test folds are never scored). The settings table of docs/model.md came from this.

    python benchmarks/validation_sweep.py --val-fraction 0.3 --out runs/sweep.jsonl \\
        "dme" "dme train.delta_scale=0.03" "dme train.delta_scale=0.03 train.pair_balanced=true" "dme-lmnn"
    python benchmarks/validation_sweep.py --dataset synthetic --fold 1 "dme seed=1"

A setting is ``METHOD [key=JSON ...]`` with the keys of ``dme.model.method.make_method`` (dotted config keys or bare
field names). Per fold it prints the best validation accuracy (DTW-MT < 10 to the medoid target), its DTW-MT, the
step it was reached and the fit's wall/CPU time; per setting the mean over folds and the accuracy pooled over all
validation pairs. Results are appended to ``--out`` as JSON lines.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from dme.data import load_dataset
from dme.evaluation.protocol import ProtocolConfig, dataset_dtw_matrix, make_splits
from dme.model.method import make_method
from dme.utils.cli_args import parse_method_spec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("settings", nargs="+", help='"METHOD key=value ..."')
    ap.add_argument("--dataset", default="robobarista-derived")
    ap.add_argument("--val-fraction", type=float, default=0.3, help="share of each fold's training objects")
    ap.add_argument("--seed", type=int, default=0, help="protocol seed (splits)")
    ap.add_argument("--fold", type=int, action="append", help="only these folds (repeatable)")
    ap.add_argument("--out", default=None, help="append one JSON line per setting here")
    args = ap.parse_args()

    ds = load_dataset(args.dataset)
    dtw = dataset_dtw_matrix(ds, progress=False)
    protocol = ProtocolConfig(
        seed=args.seed, val_fraction=args.val_fraction, folds=tuple(args.fold) if args.fold else None
    )
    splits = make_splits(ds, protocol, dtw)
    for spec in args.settings:
        method, overrides = parse_method_spec(spec, "setting")
        per = []
        for split in splits:
            t0, c0 = time.perf_counter(), time.process_time()
            m = make_method(method, progress=False, **overrides)
            m.fit(split)
            assert m.trained is not None
            best = m.trained.best
            row = {
                "fold": split.fold,
                "val_pairs": len(split.val_pairs),
                "val_accuracy": float(best["val_accuracy"]),
                "val_dtw": float(best["val_dtw"]),
                "step": int(best["step"]),
                "wall_s": round(time.perf_counter() - t0, 1),
                "cpu_s": round(time.process_time() - c0, 1),
            }
            per.append(row)
            print(f"{spec} | {row}", flush=True)
        acc = [r["val_accuracy"] for r in per]
        n = [r["val_pairs"] for r in per]
        rec = {
            "setting": spec,
            "dataset": args.dataset,
            "val_fraction": args.val_fraction,
            "mean_accuracy": float(np.mean(acc)),
            "pooled_accuracy": float(np.dot(acc, n) / sum(n)),
            "mean_dtw": float(np.mean([r["val_dtw"] for r in per])),
            "folds": per,
        }
        folds = " ".join(f"{a:.1f}" for a in acc)
        print(f"RESULT {spec}: val accuracy per fold {folds}; mean {rec['mean_accuracy']:.1f}, "
              f"pooled {rec['pooled_accuracy']:.1f}, val DTW-MT {rec['mean_dtw']:.2f}", flush=True)  # fmt: skip
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            with open(args.out, "a") as f:
                f.write(json.dumps(rec) + "\n")


if __name__ == "__main__":
    main()
