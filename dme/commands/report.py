"""``dme report``: merge the ``report.json`` of several ``dme evaluate`` runs (same dataset and protocol) into one
Table I.

    dme report runs/pack-baselines runs/pack-dme --out runs/pack
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HELP = "merge the report.json of several evaluate runs into one Table I"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("report", help=HELP, description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("runs", nargs="+", help="output directories of `dme evaluate` (same dataset and protocol)")
    p.add_argument("--out", required=True, help="output directory of the merged table, JSON and plot")
    return p


def run(args: argparse.Namespace) -> int:
    from dme.evaluation.report import markdown_table, write_report
    from dme.evaluation.run import EvaluationResult, merge_results

    runs = [EvaluationResult.from_json(json.loads((Path(d) / "report.json").read_text())) for d in args.runs]
    result = merge_results(runs)
    print(markdown_table(result))
    paths = write_report(result, args.out)
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0
