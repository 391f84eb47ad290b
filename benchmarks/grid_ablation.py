"""How much do the real pack's part grids tell the methods? Cross-validate on a copy of the pack whose 10³ grids
are shuffled among the pairs (a seeded permutation: the same grids, each now on a random other pair) or zeroed, and
compare with the same methods on the pack as it is.

    python benchmarks/grid_ablation.py --grids shuffle --method dme+mbr --method lang-grid-nn+mbr --out runs/shuffled
    python benchmarks/grid_ablation.py --grids zero --method dme --seed 1 --out runs/pack-zero-grids-seed1

``--method`` takes the names (and ``"NAME key=value ..."`` specs) of ``dme evaluate``. The report (``table.md``,
``report.json``, plot) is an ordinary ``dme evaluate`` report of the altered dataset: its data hash differs from the
pack's, so ``dme report`` will not merge it with runs on the real grids (compare the tables instead, or pass runs of
several seeds to ``dme seeds``). Only datasets that ship grids and no part point clouds can be altered this way.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from dme.data import load_dataset
from dme.data.dataset import Dataset
from dme.evaluation.methods import expand_methods, method_factory
from dme.evaluation.protocol import ProtocolConfig
from dme.evaluation.report import markdown_table, write_report
from dme.evaluation.run import evaluate

MODES = ("shuffle", "zero")


def altered_grids(ds: Dataset, mode: str, seed: int = 0) -> Dataset:
    """``ds`` with its pairs' grids permuted among the pairs (``shuffle``, seeded) or all zero (``zero``)."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
    if any(p.grid is None or p.part is not None for p in ds.pairs):
        raise ValueError(f"{ds.name}: only a dataset of grids without part point clouds can be altered")
    grids = [p.grid for p in ds.pairs]
    if mode == "shuffle":
        order = np.random.default_rng([seed, 7]).permutation(len(grids))
        grids = [grids[i] for i in order]
    else:
        grids = [np.zeros_like(g) for g in grids]
    pairs = [dataclasses.replace(p, grid=g) for p, g in zip(ds.pairs, grids, strict=True)]
    return dataclasses.replace(ds, name=f"{ds.name} (grids {mode})", pairs=pairs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="robobarista-derived")
    ap.add_argument("--grids", choices=MODES, required=True)
    ap.add_argument("--method", action="append", required=True, help="as for `dme evaluate` (repeatable)")
    ap.add_argument("--seed", type=int, default=0, help="protocol and method seed (and the permutation's)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    try:
        factories = [method_factory(n, args.seed) for n in expand_methods(args.method)]
        ds = altered_grids(load_dataset(args.dataset), args.grids, args.seed)
    except (KeyError, ValueError) as e:
        raise SystemExit(f"grid_ablation: {e.args[0] if e.args else e}") from None
    result = evaluate(ds, factories, ProtocolConfig(seed=args.seed), progress=True)
    print(markdown_table(result))
    paths = write_report(result, args.out)
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)


if __name__ == "__main__":
    main()
