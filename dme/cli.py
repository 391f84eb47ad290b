"""The ``dme`` console script: one entry point per job over one core.

dme evaluate --dataset robobarista-derived --method all-baselines --out runs/pack
dme evaluate --dataset synthetic --method lang-nn --method grid-nn
dme evaluate --dataset synthetic --method dme+mbr --method "dme+mbr train.pc_features=coarse train.use_scene=false"
dme dtw-matrix --dataset robobarista-derived          # all-pairs DTW-MT, cached
dme train ...        dme build-index ...        dme serve ...      (see ``dme COMMAND --help``)

Progress: on a terminal, tqdm bars as usual; when stderr is not a terminal (CI, ``docker logs``, a file) each bar
prints a whole line at most every ``DME_PROGRESS_INTERVAL_S`` seconds (default 30) and its final state when it
closes (:func:`progress_for_logs`, called by every entry point: ``dme``, ``dme-serve``/``python -m service``,
``python -m index_builder``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, TextIO

from dme.data.dataset import DATASET_NAMES, Dataset, load_dataset

PROGRESS_INTERVAL_S = 30.0
_ESCAPES = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


class LogProgress:
    """A stderr for logs: tqdm's carriage-return redraws become whole lines, at most one per ``interval_s``,
    plus the bar's last state when it closes (a blank redraw or a newline after a redraw); other text passes
    through unchanged. Wraps ``stream``; every other attribute is the stream's."""

    dme_log_progress = True

    def __init__(self, stream: TextIO, interval_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream
        self.interval_s = interval_s
        self._clock = clock
        self._redraw: str | None = None  # text after the last "\r" of the current write
        self._latest = ""  # the last non-blank redraw
        self._shown = ""  # the last status line written
        self._last_t = -math.inf
        self._bar_open = False
        self._after_redraw = False  # nothing but a redraw since the last line: a newline now closes the bar

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)

    def write(self, s: str) -> int:
        for piece in re.split(r"(\r|\n)", _ESCAPES.sub("", s)):
            if piece == "\r":
                self._commit()
                self._redraw = ""
            elif piece == "\n" and (self._redraw is not None or self._after_redraw):
                self._commit()
                self._close_bar()  # tqdm's close(leave=True): the final state, then its newline
            elif self._redraw is not None:
                self._redraw += piece
            elif piece:
                self._after_redraw = False
                self.stream.write(piece)
        self._commit()
        return len(s)

    def flush(self) -> None:
        self.stream.flush()

    def _commit(self) -> None:
        if self._redraw is None:
            return
        text, self._redraw = self._redraw.strip(), None
        if not text:  # a cleared bar (close with leave=False)
            self._close_bar()
            return
        self._latest, self._bar_open, self._after_redraw = text, True, True
        if self._clock() - self._last_t >= self.interval_s:
            self._show()

    def _close_bar(self) -> None:
        if self._bar_open:
            self._show()
        self._bar_open = self._after_redraw = False

    def _show(self) -> None:
        if self._latest and self._latest != self._shown:
            self.stream.write(self._latest + "\n")
            self.stream.flush()
            self._shown, self._last_t = self._latest, self._clock()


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


def progress_for_logs(interval_s: float | None = None) -> bool:
    """When stderr is not a terminal, make progress bars log-friendly: tqdm refreshes at most every third of
    ``interval_s`` (``TQDM_MININTERVAL``, read when tqdm is first imported; an explicit setting wins) and
    sys.stderr becomes a :class:`LogProgress` (a line per ``interval_s``). Idempotent; True when installed."""
    if getattr(sys.stderr, "dme_log_progress", False):  # not isinstance: `python -m dme.cli` loads this twice
        return True
    if sys.stderr is None or sys.stderr.isatty():
        return False
    interval = float(
        os.environ.get("DME_PROGRESS_INTERVAL_S", PROGRESS_INTERVAL_S) if interval_s is None else interval_s
    )
    os.environ.setdefault("TQDM_MININTERVAL", f"{interval / 3:g}")
    os.environ.setdefault("TQDM_MAXINTERVAL", f"{max(interval, 10.0):g}")
    os.environ.setdefault("TQDM_POSITION", "0")  # nested bars: no cursor moves, each redraw a line of its own
    sys.stderr = LogProgress(sys.stderr, interval)
    return True


def _add_dataset_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", choices=DATASET_NAMES, default="synthetic", help="which dataset (default: synthetic)")
    p.add_argument("--data-path", default=None, help="dataset location (default: the dataset's own default)")
    p.add_argument("--synthetic-seed", type=int, default=0, help="seed of the synthetic generator")
    p.add_argument("--synthetic-objects", type=int, default=None, help="objects in the synthetic set (default ~115)")


def dataset_from_args(args: argparse.Namespace) -> Dataset:
    options: dict[str, Any] = {}
    if args.dataset == "synthetic":
        options["seed"] = args.synthetic_seed
        if args.synthetic_objects:
            options["n_objects"] = args.synthetic_objects
    t = time.perf_counter()
    ds = load_dataset(args.dataset, args.data_path, **options)
    print(f"loaded {json.dumps(ds.summary())} in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    return ds


def parse_method_spec(spec: str, what: str = "method") -> tuple[str, dict[str, Any]]:
    """``"dme+mbr train.pc_features=coarse"`` → ``("dme+mbr", {"train.pc_features": "coarse"})`` (values as in
    :func:`parse_key_values`; an item without ``=`` exits naming ``what`` and the spec)."""
    name, *settings = spec.split()
    return name, parse_key_values(settings, f"{what} {spec!r}:")


def method_factory(spec: str, seed: int = 0) -> Callable[[], Any]:
    """A zero-argument factory for a method (a fresh instance per fold). ``spec`` is a method name, or a trained
    method's name followed by dotted config settings, ``"dme+mbr train.pc_features=coarse"``: the settings override
    the variant's config and the whole spec (whitespace normalised) names the row. Raises ``ValueError`` on an
    unknown name, a setting for a baseline, or an unknown key, before anything is trained."""
    from dme.evaluation.baselines import BASELINES, make_baseline

    name, overrides = parse_method_spec(spec)
    if name in BASELINES:
        if overrides:
            raise ValueError(f"method {spec!r}: settings apply to trained methods only ({name} is a baseline)")
        return lambda: make_baseline(name, seed=seed)
    from dme.model.method import make_method  # trained methods: dme, dme-*, sung2015

    row = " ".join(spec.split())
    make_method(name, seed=seed, **overrides)  # unknown names and keys fail here, not after the first folds
    return lambda: make_method(name, seed=seed, **overrides).named(row)


def expand_methods(names: Sequence[str]) -> list[str]:
    from dme.evaluation.baselines import BASELINES

    out: list[str] = []
    for n in names:
        for m in BASELINES if n.strip() == "all-baselines" else (" ".join(n.split()),):
            if m not in out:
                out.append(m)
    return out


def cmd_evaluate(args: argparse.Namespace) -> int:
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
    table = markdown_table(result)
    print(table)
    out = args.out or f"runs/evaluate-{ds.name}"
    paths = write_report(result, out)
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dme.evaluation.report import markdown_table, write_report
    from dme.evaluation.run import EvaluationResult, merge_results

    runs = [EvaluationResult.from_json(json.loads((Path(d) / "report.json").read_text())) for d in args.runs]
    result = merge_results(runs)
    print(markdown_table(result))
    paths = write_report(result, args.out)
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0


def cmd_dtw_matrix(args: argparse.Namespace) -> int:
    from dme.evaluation.protocol import dataset_dtw_matrix

    ds = dataset_from_args(args)
    t = time.perf_counter()
    m = dataset_dtw_matrix(ds, progress=True)
    n = m.shape[0]
    print(f"all-pairs DTW-MT over {n} trajectories ({n * (n - 1) // 2} pairs) in {time.perf_counter() - t:.2f} s")
    return 0


def _delegate(module: str, func: str) -> Callable[[argparse.Namespace, list[str]], int]:
    """Sub-commands owned by other layers take their own argv (``dme train --help`` shows their options)."""

    def run(_: argparse.Namespace, rest: list[str]) -> int:
        import importlib

        return int(getattr(importlib.import_module(module), func)(rest) or 0)

    return run


DELEGATED = {
    "train": ("dme.model.train", "main", "train the DME model (or a variant) and write a checkpoint"),
    "build-index": ("index_builder.cli", "main", "embed a trajectory library into a FAISS artifact"),
    "serve": ("service.cli", "main", "start the REST inference service"),
    "evaluate-segmentation": ("dme.segmentation.evaluate", "main", "Table II on synthetic scenes"),
    "tsne": ("dme.evaluation.tsne", "main", "t-SNE plot of the embedding space h3 for one fold"),
    "seeds": ("dme.evaluation.seeds", "main", "Table I over seed replicates of `dme evaluate` runs"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dme", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    ev = sub.add_parser("evaluate", help="cross-validate methods and write the Table I report")
    _add_dataset_args(ev)
    ev.add_argument(
        "--method",
        action="append",
        help="method name (repeatable): chance, oracle, lang-nn, grid-nn, lang-grid-nn, all-baselines, "
        "dme, dme-no-pretrain, dme-sda, dme-lmnn, dme-no-multiseg, sung2015; any but chance/oracle with the suffix "
        "+mbr for consensus decoding, e.g. dme+mbr; a trained method may be followed by config settings, "
        "'dme+mbr train.pc_features=coarse train.use_scene=false', which then name its row (default: all-baselines, "
        "which includes the NN +mbr rows; without labelled scenes, e.g. the real pack, dme has no multiple "
        "segmentations either)",
    )
    ev.add_argument("--fold", type=int, action="append", help="only these folds (repeatable; default all)")
    ev.add_argument("--seed", type=int, default=0, help="seed of the validation split and of the methods")
    ev.add_argument(
        "--target",
        choices=("auto", "medoid"),
        default="auto",
        help="what a pick is scored against: auto = the expert demo where the dataset has one (synthetic), else the "
        "medoid of the pair's crowd demos (the real pack); medoid = the medoid on any dataset (default: auto)",
    )
    ev.add_argument("--out", default=None, help="output directory (default runs/evaluate-DATASET)")
    ev.add_argument("--quiet", action="store_true", help="no progress output")
    ev.set_defaults(func=cmd_evaluate)

    rp = sub.add_parser("report", help="merge the report.json of several evaluate runs into one Table I")
    rp.add_argument("runs", nargs="+", help="output directories of `dme evaluate` (same dataset and protocol)")
    rp.add_argument("--out", required=True, help="output directory of the merged table, JSON and plot")
    rp.set_defaults(func=cmd_report)

    dm = sub.add_parser("dtw-matrix", help="compute (and cache) the all-pairs DTW-MT matrix of a dataset")
    _add_dataset_args(dm)
    dm.set_defaults(func=cmd_dtw_matrix)

    for name, (_, _, help_text) in DELEGATED.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    progress_for_logs()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in DELEGATED:
        module, func, _ = DELEGATED[argv[0]]
        return _delegate(module, func)(argparse.Namespace(), argv[1:])
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
