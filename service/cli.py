"""``dme serve``: run the inference service with uvicorn (one worker; threads pinned by the settings).

    dme serve --artifact artifacts/default --port 8000
    python -m service --artifact artifacts/default

Every ``--option`` overrides the matching ``DME_*`` environment variable (see :mod:`service.config`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def configure(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--artifact", default=None, help="artifact directory (DME_ARTIFACT)")
    parser.add_argument("--host", default=None, help="listen address (DME_HOST, default 0.0.0.0)")
    parser.add_argument("--port", type=int, default=None, help="listen port (DME_PORT, default 8000)")
    parser.add_argument("--log-level", default=None, help="uvicorn log level (DME_LOG_LEVEL)")
    return parser


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from service.config import Settings
    from service.main import create_app

    overrides = {
        k: v
        for k, v in {
            "artifact": args.artifact,
            "host": args.host,
            "port": args.port,
            "log_level": args.log_level,
        }.items()
        if v is not None
    }
    settings = Settings(**overrides)
    app = create_app(settings)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level=settings.log_level, access_log=False)
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    """Register ``serve`` on an argparse sub-command set."""
    p = subparsers.add_parser("serve", help="run the REST inference service")
    configure(p)
    p.set_defaults(func=run)
    return p


def serve_main(argv: Sequence[str] | None = None) -> int:
    parser = configure(argparse.ArgumentParser(prog="dme serve", description=__doc__))
    return run(parser.parse_args(argv))


main = serve_main  # the name dme/cli.py delegates to
