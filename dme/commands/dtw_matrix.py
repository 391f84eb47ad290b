"""``dme dtw-matrix``: compute (and cache) the all-pairs DTW-MT matrix of a dataset's trajectories.

dme dtw-matrix --dataset robobarista-derived
"""

from __future__ import annotations

import argparse
import time

from dme.utils.cli_args import add_dataset_args, dataset_from_args

HELP = "compute (and cache) the all-pairs DTW-MT matrix of a dataset"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "dtw-matrix", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    add_dataset_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    from dme.evaluation.protocol import dataset_dtw_matrix

    ds = dataset_from_args(args)
    t = time.perf_counter()
    m = dataset_dtw_matrix(ds, progress=True)
    n = m.shape[0]
    print(f"all-pairs DTW-MT over {n} trajectories ({n * (n - 1) // 2} pairs) in {time.perf_counter() - t:.2f} s")
    return 0
