"""``dme sim-eval``: closed-loop success in MuJoCo of the expert, the artifact's scene path and a blind baseline.

    dme sim-eval --artifact artifacts/default --episodes 30 --split val --seed 0 --out runs/sim-eval
    dme sim-eval --help

Options: ``--artifact --episodes N --objects a,b --split val|test|all --rows expert,dme,blind --seed --out DIR``.
The evaluation lives in ``index_builder/sim_eval.py`` (it loads the artifact, which the core does not
import), so this command runs it as its own process, ``python -m index_builder sim-eval ARGS``; the rest of
the command line is passed on unchanged. With ``--url URL`` the dme row asks a running service instead, in
this process (:mod:`dme.sim.http`).
"""

from __future__ import annotations

import argparse

from dme.commands.external import MODULE_OWNED, exec_command

NAME = "sim-eval"


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        NAME, help=MODULE_OWNED[NAME][3] + " (expert, dme, blind rows)", add_help=False, prefix_chars="\0"
    )
    p.add_argument("argv", nargs=argparse.REMAINDER)


def uses_service(argv: list[str]) -> bool:
    """``--url`` given: the dme row is the running service's (:mod:`dme.sim.http`), no artifact is loaded here."""
    return any(a == "--url" or a.startswith("--url=") for a in argv)


def run(args: argparse.Namespace) -> int:
    """Replace this process with the evaluation's (its exit status and signals are then its own)."""
    if uses_service(list(args.argv)):
        from dme.sim.http import main

        return main(list(args.argv))
    return exec_command(NAME, list(args.argv))
