"""Commands owned by the layers above the core, run as their own process so that the core never imports them:
``dme build-index`` = ``python -m index_builder`` (``dme-build-index``), ``dme serve`` = ``python -m service``
(``dme-serve``), ``dme evaluate-scenes`` = ``python -m index_builder evaluate-scenes`` (and ``dme sim-eval``'s
in-process runner, :mod:`.sim_eval`). The rest of the command line is passed on unchanged (``dme serve --help``
shows the service's options).

    dme build-index --checkpoint dme/weights/default --dataset synthetic --out artifacts/default
    dme serve --artifact artifacts/default --port 8000
    dme evaluate-scenes --artifact artifacts/default --scenes .cache/dme/scene-bench --split val --out runs/val
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys

# command → (python -m target and its leading arguments, a module the target needs: absent means its extra is not
# installed, the distribution to install, help)
EXTERNAL: dict[str, tuple[tuple[str, ...], str, str, str]] = {
    "build-index": (("index_builder",), "faiss", "dme", "embed a trajectory library into a FAISS artifact"),
    "serve": (("service",), "fastapi", "dme[service]", "start the REST inference service"),
    "evaluate-scenes": (
        ("index_builder", "evaluate-scenes"),
        "faiss",
        "dme",
        "score an artifact's scene path on a labelled scene set",
    ),
}
# run by their own modules, which call :func:`command_line` / :func:`exec_command`
MODULE_OWNED: dict[str, tuple[tuple[str, ...], str, str, str]] = {
    "sim-eval": (("index_builder", "sim-eval"), "faiss", "dme", "closed-loop success in MuJoCo"),
}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    for name, (_, _, _, help_text) in EXTERNAL.items():
        p = subparsers.add_parser(name, help=help_text, add_help=False, prefix_chars="\0")
        p.add_argument("argv", nargs=argparse.REMAINDER)
        p.set_defaults(external=name)


def command_line(name: str, argv: list[str]) -> list[str]:
    """The process that runs ``dme NAME ARGV``; SystemExit naming the missing package when it cannot run."""
    target, needs, install, _ = {**EXTERNAL, **MODULE_OWNED}[name]
    for module in (target[0], needs):
        if importlib.util.find_spec(module) is None:
            raise SystemExit(f"dme {name}: {module!r} is not installed (pip install '{install}')")
    return [sys.executable, "-m", *target, *argv]


def run(args: argparse.Namespace) -> int:
    """Replace this process with the target's (signals and the exit status are then the target's own)."""
    return exec_command(args.external, list(args.argv))


def exec_command(name: str, argv: list[str]) -> int:
    """Replace this process with the one of :func:`command_line`."""
    cmd = command_line(name, argv)
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(cmd[0], cmd)
    return 0  # not reached: execv returns only by raising
