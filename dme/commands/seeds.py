"""``dme seeds``: Table I over seed replicates of ``dme evaluate`` runs (seeds.md, seeds.json, seeds.png).

    dme evaluate --dataset robobarista-derived --method dme --method dme-lmnn --seed 1 --out runs/seed1
    dme seeds runs/seed0 runs/seed1 runs/seed2 --out runs/seeds
    dme seeds runs/seed0 runs/seed1 --skip runs/seed0:dme --out runs/seeds     # leave a row of one run out

The rows, table and plot: :mod:`dme.evaluation.seeds`.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

HELP = "Table I over seed replicates of `dme evaluate` runs"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("seeds", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("runs", nargs="+", help="output directories of `dme evaluate` (one seed each)")
    p.add_argument("--out", required=True, help="directory for seeds.md, seeds.json and seeds.png")
    p.add_argument("--reference", default="dme", help="method the per-seed differences are taken against")
    p.add_argument(
        "--skip",
        action="append",
        default=[],
        metavar="RUN:METHOD",
        help="leave METHOD of run directory RUN out (e.g. an older row that another run replaces)",
    )
    return p


def run(args: argparse.Namespace) -> int:
    from dme.evaluation.run import EvaluationResult
    from dme.evaluation.seeds import markdown, plot, seed_rows

    try:
        results = [EvaluationResult.from_json(json.loads((Path(d) / "report.json").read_text())) for d in args.runs]
        for spec in args.skip:
            run_dir, sep, method = spec.rpartition(":")
            if not sep or run_dir not in args.runs:
                raise ValueError(f"--skip {spec!r}: expected RUN:METHOD with RUN one of the run directories")
            results[args.runs.index(run_dir)].methods.pop(method, None)
        rows = seed_rows(results)
    except (OSError, ValueError, KeyError) as exc:
        print(f"dme seeds: {exc}", file=sys.stderr)
        return 2
    text = markdown(rows, args.reference)
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "seeds.md").write_text(text)
    (out / "seeds.json").write_text(json.dumps([asdict(r) for r in rows], indent=1))
    target = " (target: medoid crowd demo)" if results[0].protocol.get("target") == "medoid" else ""
    plot(rows, out / "seeds.png", f"Accuracy over seeds — {results[0].dataset['name']}{target}")
    return 0
