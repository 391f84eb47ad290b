"""The ``dme`` console script: a thin dispatcher over the command modules of :mod:`dme.commands`.

dme evaluate --dataset robobarista-derived --method all-baselines --out runs/pack
dme evaluate --dataset synthetic --method dme+mbr --method "dme+mbr train.pc_features=coarse train.use_scene=false"
dme train --dataset synthetic --fold all --out runs/default-checkpoint
dme dtw-matrix --dataset robobarista-derived          # all-pairs DTW-MT, cached
dme build-index ...   dme serve ...                   # = dme-build-index / dme-serve (their own processes)
(see ``dme COMMAND --help``)

Progress: on a terminal, tqdm bars as usual; when stderr is not a terminal (CI, ``docker logs``, a file) each bar
prints a whole line at most every ``DME_PROGRESS_INTERVAL_S`` seconds (default 30) (:mod:`dme.utils.progress`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from dme.commands import (
    build_scenes,
    dtw_matrix,
    evaluate,
    evaluate_segmentation,
    example_scene,
    external,
    report,
    seeds,
    sim_eval,
    train,
    tsne,
)
from dme.utils.progress import progress_for_logs

# every module of dme/commands, in the order of `dme --help`; each has add_parser(subparsers) and run(args) -> int
COMMANDS = [
    evaluate,
    report,
    train,
    dtw_matrix,
    evaluate_segmentation,
    tsne,
    seeds,
    build_scenes,
    example_scene,
    external,
    sim_eval,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dme", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        before = set(sub.choices)
        module.add_parser(sub)
        for name in set(sub.choices) - before:
            sub.choices[name].set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    progress_for_logs()
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return int(args._run(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
