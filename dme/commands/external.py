"""Commands owned by the layers above the core, run as their own process so that the core never imports them:
``dme build-index`` = ``python -m index_builder`` (``dme-build-index``), ``dme serve`` = ``python -m service``
(``dme-serve``). The rest of the command line is passed on unchanged (``dme serve --help`` shows the service's
options).

    dme build-index --checkpoint runs/default-checkpoint --dataset synthetic --out artifacts/default
    dme serve --artifact artifacts/default --port 8000
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys

# command → (python -m target, a module the target needs: absent means its extra is not installed, help)
EXTERNAL: dict[str, tuple[str, str, str, str]] = {
    "build-index": ("index_builder", "faiss", "dme", "embed a trajectory library into a FAISS artifact"),
    "serve": ("service", "fastapi", "dme[service]", "start the REST inference service"),
}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    for name, (_, _, _, help_text) in EXTERNAL.items():
        p = subparsers.add_parser(name, help=help_text, add_help=False, prefix_chars="\0")
        p.add_argument("argv", nargs=argparse.REMAINDER)
        p.set_defaults(external=name)


def command_line(name: str, argv: list[str]) -> list[str]:
    """The process that runs ``dme NAME ARGV``; SystemExit naming the missing package when it cannot run."""
    target, needs, install, _ = EXTERNAL[name]
    for module in (target, needs):
        if importlib.util.find_spec(module) is None:
            raise SystemExit(f"dme {name}: {module!r} is not installed (pip install '{install}')")
    return [sys.executable, "-m", target, *argv]


def run(args: argparse.Namespace) -> int:
    """Replace this process with the target's (signals and the exit status are then the target's own)."""
    cmd = command_line(args.external, list(args.argv))
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(cmd[0], cmd)
    return 0  # not reached: execv returns only by raising
