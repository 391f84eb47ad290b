"""``dme build-index``: command-line entry of the index builder.

    dme build-index --checkpoint runs/ckpt --dataset synthetic --out artifacts/default
    dme-build-index --checkpoint runs/ckpt --dataset synthetic --out artifacts/default --index hnsw
    dme build-index --library my_library --checkpoint runs/ckpt --out artifacts/mine   # docs/library-format.md
    dme build-index --base artifacts/mine --add more_demos                              # a new version, in place
    python -m index_builder ...                  # the same

Wire into another argparse CLI with ``add_parser(subparsers)`` (sets ``func`` to :func:`run`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from dme.utils.cli_args import parse_key_values
from dme.utils.progress import progress_for_logs
from index_builder.artifact import ArtifactError
from index_builder.faiss_index import IndexConfig


def configure(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument(
        "--checkpoint",
        default=None,
        help="DME checkpoint directory (from `dme train`), or an artifact (its model); required unless --base",
    )
    parser.add_argument(
        "--library", default=None, metavar="DIR", help="a user library directory (docs/library-format.md)"
    )
    parser.add_argument("--base", default=None, metavar="ARTIFACT", help="with --add: the artifact to extend")
    parser.add_argument(
        "--add", default=None, metavar="DIR", help="with --base: a user library whose demonstrations are added"
    )
    parser.add_argument("--dataset", default="synthetic", help="dataset name: synthetic, robobarista-derived, ...")
    parser.add_argument("--data-path", default=None, help="dataset location (overrides the default)")
    parser.add_argument(
        "--dataset-option",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="loader option, e.g. --dataset-option n_objects=12 (value parsed as JSON when possible)",
    )
    parser.add_argument(
        "--out", default=None, help="artifact directory to publish (replaced atomically; with --add default --base)"
    )
    parser.add_argument("--index", choices=["flat", "ivf", "hnsw"], default="flat", help="index kind (flat = exact)")
    parser.add_argument("--nlist", type=int, default=0, help="IVF lists (0: 4·√n)")
    parser.add_argument("--nprobe", type=int, default=16, help="IVF lists searched per query")
    parser.add_argument("--hnsw-m", type=int, default=32, help="HNSW graph degree")
    parser.add_argument("--ef-search", type=int, default=64, help="HNSW efSearch")
    parser.add_argument("--ef-construction", type=int, default=80, help="HNSW efConstruction")
    parser.add_argument(
        "--hnsw-metric",
        choices=["l2", "ip"],
        default="l2",
        help="HNSW graph metric: l2 = on the MIPS→L2 reduction (default), ip = METRIC_INNER_PRODUCT",
    )
    parser.add_argument("--batch-size", type=int, default=1024, help="trajectories embedded per batch")
    parser.add_argument("--no-segments", action="store_true", help="skip the training-segment database")
    parser.add_argument(
        "--dtw-matrix-max",
        type=int,
        default=5000,
        help="write the library's all-pairs DTW-MT matrix (decode=mbr) only for libraries of at most this many "
        "trajectories (0: never)",
    )
    parser.add_argument(
        "--segments-dataset",
        default=None,
        metavar="DATASET",
        help="build the training-segment database (part ranking) from this dataset instead of --dataset, e.g. a "
        "household library ranked with the synthetic world's segments (loaded with default options)",
    )
    parser.add_argument(
        "--ranking-language",
        choices=["bow", "minilm", "both"],
        default="bow",
        help="the part ranking's instruction similarity: bow = tf-idf (default), minilm = the sentence encoder "
        "(its embeddings of the training instructions are stored in segments.npz), both = the mean of the two",
    )
    parser.add_argument(
        "--segmentation",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="segmentation setting (dme.segmentation.candidates.SegmentationConfig), e.g. --segmentation panels=true;"
        " recorded in segments.npz, so the service segments scenes the same way",
    )
    parser.add_argument(
        "--scene-segmentation",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="segmentation setting for the scenes the service segments only (on top of --segmentation; the training "
        "scenes of the segment database do not get it), e.g. --scene-segmentation panels=true",
    )
    parser.add_argument(
        "--ranking",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="ranking setting (dme.segmentation.ranking_config.RankingConfig), e.g. --ranking size_sigma=0.5",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    from dme.data.types import DataError
    from index_builder.builder import BuildConfig, build_artifact  # imports tqdm: after progress_for_logs

    if (args.base is None) != (args.add is None):
        print("build-index: error: --base and --add go together (--base ARTIFACT --add DIR)", file=sys.stderr)
        return 2
    if args.base is not None and args.library is not None:
        print(
            "build-index: error: --library builds a new artifact, --base/--add extends one: pick one", file=sys.stderr
        )
        return 2
    if args.base is None and (args.checkpoint is None or args.out is None):
        print("build-index: error: --checkpoint and --out are required (unless --base ... --add ...)", file=sys.stderr)
        return 2

    config = BuildConfig(
        checkpoint=args.checkpoint or "",
        dataset=args.dataset,
        data_path=args.data_path,
        dataset_options=parse_key_values(args.dataset_option, "--dataset-option"),
        index=IndexConfig(
            kind=args.index,
            nlist=args.nlist,
            nprobe=args.nprobe,
            hnsw_m=args.hnsw_m,
            ef_construction=args.ef_construction,
            ef_search=args.ef_search,
            hnsw_metric=args.hnsw_metric,
        ),
        batch_size=args.batch_size,
        segments=not args.no_segments,
        segments_dataset=args.segments_dataset,
        dtw_matrix_max=args.dtw_matrix_max,
        ranking_language=args.ranking_language,
        segmentation=parse_key_values(args.segmentation, "--segmentation"),
        scene_segmentation=parse_key_values(args.scene_segmentation, "--scene-segmentation"),
        ranking=parse_key_values(args.ranking, "--ranking"),
    )
    out = args.out or args.base
    try:
        if args.base is not None:  # a new version of an artifact with a user library's demonstrations added
            from index_builder.user_library import extend_artifact

            manifest = extend_artifact(args.base, args.add, out, args.checkpoint)
        elif args.library is not None:
            from index_builder.user_library import build_from_library

            manifest = build_from_library(args.library, args.checkpoint, out, config)
        else:
            manifest = build_artifact(config, out)
    except (ArtifactError, DataError) as exc:
        print(f"build-index: error: {exc}", file=sys.stderr)
        return 2
    extra = {"library_version": manifest["library_version"]} if "library_version" in manifest else {}
    print(json.dumps({"artifact": out, "version": manifest["artifact_version"], **extra, **manifest["counts"]}))
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    """Register ``build-index`` on an argparse sub-command set."""
    p = subparsers.add_parser("build-index", help="embed a trajectory library into a FAISS artifact")
    configure(p)
    p.set_defaults(func=run)
    return p


def build_index_main(argv: Sequence[str] | None = None) -> int:
    progress_for_logs()
    parser = configure(argparse.ArgumentParser(prog="dme build-index", description=__doc__))
    return run(parser.parse_args(argv))


main = build_index_main  # the console script dme-build-index (pyproject.toml)
