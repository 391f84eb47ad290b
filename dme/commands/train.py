"""``dme train``: train the DME model (or a variant) on a fold's training side and write a checkpoint.

    dme train --dataset robobarista-derived --fold 1 --out runs/dme-fold1
    dme train --dataset synthetic --fold all --out artifacts/dme           # the deployable model
    dme train --config artifacts/dme/config.json --out artifacts/dme-again  # reproduce a checkpoint
    dme train --dataset robobarista-derived --fold 1 --method dme-lmnn --set train.t_s=5 --out runs/lmnn-fold1

Training itself: :func:`dme.model.train.fit_dme` (docs/method.md §3).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from dme.model.config import RunConfig, config_for_method
from dme.utils.cli_args import parse_key_values

HELP = "train the DME model (or a variant) and write a checkpoint"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("train", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--dataset", default=None, help="synthetic | robobarista-derived | robobarista")
    p.add_argument("--data-path", default=None)
    p.add_argument("--fold", default=None, help="a fold number, or 'all' for the deployable model")
    p.add_argument(
        "--method", default=None, help="dme | dme-no-pretrain | dme-sda | dme-lmnn | dme-no-multiseg | sung2015 (+mbr)"
    )
    p.add_argument("--config", default=None, help="a config.json (e.g. a checkpoint's) to start from")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="e.g. train.t_s=5")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--out", required=True, help="checkpoint directory to write")
    p.add_argument("--no-progress", action="store_true")
    return p


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The run config of ``dme train``'s options: ``--config`` (or the defaults), then ``--method``, the
    dataset/fold/seed options and ``--set`` items."""
    path = getattr(args, "config", None)
    base = RunConfig.from_json(Path(path).read_text()) if path else RunConfig()
    over: dict[str, Any] = {}
    if getattr(args, "dataset", None):
        over["dataset"] = args.dataset
    if getattr(args, "data_path", None):
        over["data_path"] = args.data_path
    fold = getattr(args, "fold", None)
    if fold is not None:
        over["fold"] = "all" if str(fold) == "all" else int(fold)
    if getattr(args, "seed", None) is not None:
        over["train.seed"] = args.seed
    if getattr(args, "no_progress", False):
        over["train.progress"] = False
    over.update(parse_key_values(getattr(args, "set", []) or [], "--set"))
    method = getattr(args, "method", None)
    if method:
        return config_for_method(method, base, **over)
    return base.override(**over) if over else base


def run(args: argparse.Namespace) -> int:
    """Train on a fold's training side (or every object with ``--fold all``), write a checkpoint."""
    from dme.data import load_dataset
    from dme.model.checkpoint import save_checkpoint
    from dme.model.method import fit_split, split_for_training

    config = config_from_args(args)
    ds = load_dataset(config.dataset, config.data_path, **config.dataset_options)
    split = split_for_training(ds, config.fold, seed=config.train.seed)
    trained = fit_split(split, config)
    metrics = {**trained.best, "train_seconds": trained.seconds}
    path = save_checkpoint(args.out, trained, dataset=ds, fold=config.fold, metrics=metrics)
    print(json.dumps({"checkpoint": str(path), **metrics}, indent=1))
    return 0
