"""``dme evaluate``: cross-validate methods and write the Table I report (table, JSON, plot).

dme evaluate --dataset robobarista-derived --method all-baselines --out runs/pack
dme evaluate --dataset synthetic --method lang-nn --method grid-nn
dme evaluate --dataset synthetic --method dme+mbr --method "dme+mbr train.pc_features=coarse train.use_scene=false"
dme evaluate --dataset robobarista-derived --method dme --target medoid --seed 1 --out runs/seed1
"""

from __future__ import annotations

import argparse
import sys

from dme.utils.cli_args import add_dataset_args, dataset_from_args

HELP = "cross-validate methods and write the Table I report"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("evaluate", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    add_dataset_args(p)
    p.add_argument(
        "--method",
        action="append",
        help="method name (repeatable): chance, oracle, lang-nn, grid-nn, lang-grid-nn, all-baselines, "
        "dme, dme-no-pretrain, dme-sda, dme-lmnn, dme-no-multiseg, sung2015; any but chance/oracle with the suffix "
        "+mbr for consensus decoding, e.g. dme+mbr; a trained method may be followed by config settings, "
        "'dme+mbr train.pc_features=coarse train.use_scene=false', which then name its row (default: all-baselines, "
        "which includes the NN +mbr rows; without labelled scenes, e.g. the real pack, dme has no multiple "
        "segmentations either)",
    )
    p.add_argument("--fold", type=int, action="append", help="only these folds (repeatable; default all)")
    p.add_argument("--seed", type=int, default=0, help="seed of the validation split and of the methods")
    p.add_argument(
        "--target",
        choices=("auto", "medoid"),
        default="auto",
        help="what a pick is scored against: auto = the expert demo where the dataset has one (synthetic), else the "
        "medoid of the pair's crowd demos (the real pack); medoid = the medoid on any dataset (default: auto)",
    )
    p.add_argument("--out", default=None, help="output directory (default runs/evaluate-DATASET)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def run(args: argparse.Namespace) -> int:
    from dme.evaluation.methods import expand_methods, method_factory
    from dme.evaluation.protocol import ProtocolConfig
    from dme.evaluation.report import markdown_table, write_report
    from dme.evaluation.run import evaluate

    names = expand_methods(args.method or ["all-baselines"])
    try:  # a bad name or setting fails now, before the dataset is loaded
        factories = [method_factory(n, args.seed) for n in names]
    except (KeyError, ValueError, TypeError) as e:
        raise SystemExit(f"dme evaluate: {e.args[0] if e.args else e}") from None
    ds = dataset_from_args(args)
    config = ProtocolConfig(seed=args.seed, folds=tuple(args.fold) if args.fold else None, target=args.target)
    result = evaluate(ds, factories, config, progress=not args.quiet)
    print(markdown_table(result))
    paths = write_report(result, args.out or f"runs/evaluate-{ds.name}")
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0
