"""``dme evaluate-scenes``: an artifact's full scene path scored on a labelled scene set.

    dme evaluate-scenes --artifact artifacts/default --scenes .cache/dme/scene-bench --split all --out runs/scene-eval
    dme evaluate-scenes --help

The evaluation lives in ``index_builder/evaluate_scenes.py`` (it loads the artifact, which the core does not
import), so this command runs it as its own process, ``python -m index_builder evaluate-scenes ARGS``; the rest of
the command line is passed on unchanged.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys

NAME = "evaluate-scenes"
TARGET = "index_builder"  # python -m TARGET NAME ...


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        NAME, help="score an artifact's scene path on a labelled scene set", add_help=False, prefix_chars="\0"
    )
    p.add_argument("argv", nargs=argparse.REMAINDER)


def command_line(argv: list[str]) -> list[str]:
    """The process that runs ``dme evaluate-scenes ARGV``; SystemExit when the index builder is not installed."""
    for module in (TARGET, "faiss"):
        if importlib.util.find_spec(module) is None:
            raise SystemExit(f"dme {NAME}: {module!r} is not installed (pip install dme)")
    return [sys.executable, "-m", TARGET, NAME, *argv]


def run(args: argparse.Namespace) -> int:
    """Replace this process with the evaluation's (its exit status and signals are then its own)."""
    cmd = command_line(list(args.argv))
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(cmd[0], cmd)
    return 0  # not reached
