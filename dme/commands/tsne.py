"""``dme tsne``: t-SNE plot of the embedding space h3 for one fold (trains the method on that fold first).

    dme tsne --dataset synthetic --method dme --fold 1 --out runs/tsne-synthetic.png

The plot itself: :func:`dme.evaluation.tsne.plot_tsne`.
"""

from __future__ import annotations

import argparse
import sys

from dme.utils.cli_args import add_dataset_args, dataset_from_args

HELP = "t-SNE plot of the embedding space h3 for one fold"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("tsne", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    add_dataset_args(p)
    p.add_argument("--method", default="dme", help="a DME variant (dme, dme-no-pretrain, dme-sda, dme-lmnn)")
    p.add_argument("--fold", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="PNG path (default runs/tsne-DATASET-foldK.png)")
    return p


def run(args: argparse.Namespace) -> int:
    from dme.evaluation.protocol import ProtocolConfig, make_splits
    from dme.evaluation.tsne import plot_tsne
    from dme.model.method import make_method

    ds = dataset_from_args(args)
    split = make_splits(ds, ProtocolConfig(seed=args.seed, folds=(args.fold,)))[0]
    method = make_method(args.method, seed=args.seed)
    method.fit(split)
    out = plot_tsne(method, split, args.out or f"runs/tsne-{ds.name}-fold{args.fold}.png", seed=args.seed)
    print(f"wrote {out}", file=sys.stderr)
    return 0
