"""Command-line arguments every command shares: ``KEY=VALUE`` items, method specs and the dataset options.

from dme.utils.cli_args import add_dataset_args, dataset_from_args, parse_key_values, parse_method_spec
add_dataset_args(parser)                # --dataset, --data-path, --synthetic-seed, --synthetic-objects
ds = dataset_from_args(parser.parse_args())
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from typing import Any

from dme.data.dataset import Dataset
from dme.data.loading import DATASET_NAMES, load_dataset


def parse_key_values(items: Sequence[str], flag: str) -> dict[str, Any]:
    """``KEY=VALUE`` command-line items → dict, each value parsed as JSON when it is (numbers, true/false, quoted
    strings, lists) and kept as the bare string otherwise (``train.pretrain=sda``); an item without ``=`` exits
    with a message naming ``flag``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"{flag} {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def parse_method_spec(spec: str, what: str = "method") -> tuple[str, dict[str, Any]]:
    """``"dme+mbr train.pc_features=coarse"`` → ``("dme+mbr", {"train.pc_features": "coarse"})`` (values as in
    :func:`parse_key_values`; an item without ``=`` exits naming ``what`` and the spec)."""
    name, *settings = spec.split()
    return name, parse_key_values(settings, f"{what} {spec!r}:")


def add_dataset_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", choices=DATASET_NAMES, default="synthetic", help="which dataset (default: synthetic)")
    p.add_argument("--data-path", default=None, help="dataset location (default: the dataset's own default)")
    p.add_argument("--synthetic-seed", type=int, default=0, help="seed of the synthetic generator")
    p.add_argument("--synthetic-objects", type=int, default=None, help="objects in a generated set (default 115)")


def dataset_from_args(args: argparse.Namespace) -> Dataset:
    """The dataset of :func:`add_dataset_args`' options; prints its summary and load time on stderr."""
    options: dict[str, Any] = {}
    if args.dataset in ("synthetic", "household"):  # the generated worlds
        options["seed"] = args.synthetic_seed
        if args.synthetic_objects:
            options["n_objects"] = args.synthetic_objects
    t = time.perf_counter()
    ds = load_dataset(args.dataset, args.data_path, **options)
    print(f"loaded {json.dumps(ds.summary())} in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    return ds
