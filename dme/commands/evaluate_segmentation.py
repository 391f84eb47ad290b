"""``dme evaluate-segmentation``: Table II on the synthetic scenes, 5-fold by object.

    dme evaluate-segmentation                                  # segmentation + ranking success
    dme evaluate-segmentation --pointing-sigma 0.03            # with the simulated pointed 3D point
    dme evaluate-segmentation --paper-ranking                  # the paper's ψ (no spatial words, previous constants)
    dme evaluate-segmentation --no-tune                        # our ψ with the fixed RankingConfig defaults
    dme evaluate-segmentation --end-to-end --fold 1            # + trajectory accuracy (trains a DME model per fold)
    dme evaluate-segmentation --end-to-end --method dme-no-multiseg --out runs/seg-no-multiseg.json

The report itself: :func:`dme.segmentation.evaluate.segmentation_report`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dme.utils.cli_args import add_dataset_args, dataset_from_args

HELP = "Table II on synthetic scenes"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "evaluate-segmentation", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    add_dataset_args(p)
    p.add_argument("--fold", type=int, action="append", help="only these folds (repeatable; default all)")
    p.add_argument("--pointing-sigma", type=float, default=None, help="simulate pointing for identical parts (m)")
    p.add_argument("--end-to-end", action="store_true", help="also trajectory accuracy with a DME model per fold")
    p.add_argument("--method", default="dme", help="the model of --end-to-end: dme (default), dme-no-multiseg, ...")
    p.add_argument("--paper-ranking", action="store_true", help="rank with the paper's ψ (PAPER_RANKING), not ours")
    p.add_argument("--no-tune", action="store_true", help="fixed ranking constants (default: tuned per split)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="JSON report path (default runs/segmentation-DATASET.json)")
    return p


def run(args: argparse.Namespace) -> int:
    from dme.segmentation.evaluate import ablation_markdown, fold_predictors, report_markdown, segmentation_report
    from dme.segmentation.ranking_config import PAPER_RANKING

    ds = dataset_from_args(args)
    if not ds.scenes:
        print(f"dataset {ds.name!r} has no labelled scenes; Table II needs the synthetic set", file=sys.stderr)
        return 2
    folds = args.fold or ds.fold_numbers
    predict = fold_predictors(ds, folds, args.seed, args.method) if args.end_to_end else None
    rcfg = PAPER_RANKING if args.paper_ranking else None
    report = segmentation_report(
        ds,
        folds=folds,
        predict=predict,
        pointing_sigma=args.pointing_sigma,
        rank_config=rcfg,
        tune=not (args.no_tune or args.paper_ranking),
    )
    print(report_markdown(report))
    print()
    print(ablation_markdown(report))
    out = Path(args.out or f"runs/segmentation-{ds.name}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1, default=str))
    print(f"wrote {out}", file=sys.stderr)
    return 0
