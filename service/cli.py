"""``dme serve``: run the inference service with uvicorn (threads pinned by the settings); the argument parsing.

    dme serve --artifact artifacts/default --port 8000
    DME_WORKERS=2 dme serve                      # two worker processes (each its own model and index)
    python -m service --artifact artifacts/default

Every ``--option`` overrides the matching ``DME_*`` environment variable (see :mod:`service.config`). The server
itself (connection limits, header deadline, worker supervisor) is :mod:`service.server`.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def configure(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--artifact", default=None, help="artifact directory (DME_ARTIFACT)")
    parser.add_argument("--host", default=None, help="listen address (DME_HOST, default 0.0.0.0)")
    parser.add_argument("--port", type=int, default=None, help="listen port (DME_PORT, default 8000)")
    parser.add_argument("--log-level", default=None, help="uvicorn log level (DME_LOG_LEVEL)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (DME_WORKERS, default 1)")
    return parser


def run(args: argparse.Namespace) -> int:
    from service.config import Settings
    from service.server import serve

    overrides = {
        k: v
        for k, v in {
            "artifact": args.artifact,
            "host": args.host,
            "port": args.port,
            "log_level": args.log_level,
            "workers": getattr(args, "workers", None),
        }.items()
        if v is not None
    }
    serve(Settings(**overrides), overrides)  # the settings are validated here, before any worker starts
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    """Register ``serve`` on an argparse sub-command set."""
    p = subparsers.add_parser("serve", help="run the REST inference service")
    configure(p)
    p.set_defaults(func=run)
    return p


def serve_main(argv: Sequence[str] | None = None) -> int:
    from dme.utils.progress import progress_for_logs

    progress_for_logs()
    parser = configure(argparse.ArgumentParser(prog="dme serve", description=__doc__))
    return run(parser.parse_args(argv))


main = serve_main  # the console script dme-serve (pyproject.toml)
