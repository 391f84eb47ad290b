"""The private uvicorn API that ``service/server.py`` builds on (``header_timeout_protocol`` subclasses
``uvicorn.protocols.http.h11_impl.H11Protocol``): the exact names it uses still exist and mean the same. A uvicorn
release that moves them fails here, not in production; widen the uvicorn range in pyproject.toml only with this
green.

    pytest tests/service/test_uvicorn_private_api.py
"""

from __future__ import annotations

import asyncio
import importlib.metadata
import tomllib
from pathlib import Path

import h11
import pytest
from packaging.requirements import Requirement
from packaging.version import Version
from uvicorn.config import Config
from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.server import ServerState

from service.server import header_timeout_protocol

ROOT = Path(__file__).resolve().parents[2]
# the H11Protocol methods the subclass overrides and calls through super()
OVERRIDDEN = ("connection_made", "data_received", "handle_events", "on_response_complete", "connection_lost")


async def _app(scope: dict, receive: object, send: object) -> None:  # pragma: no cover - never called
    raise AssertionError


def test_installed_uvicorn_is_in_the_declared_range() -> None:
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["service"]
    uvicorn = next(r for r in map(Requirement, extra) if r.name == "uvicorn")
    assert Version(importlib.metadata.version("uvicorn")) in uvicorn.specifier
    assert not list(uvicorn.specifier.filter([Version("999")])), "the uvicorn range needs an upper bound"


def test_h11_protocol_still_has_the_names_the_service_uses() -> None:
    for name in OVERRIDDEN:
        assert callable(getattr(H11Protocol, name, None)), f"H11Protocol.{name} moved"
    loop = asyncio.new_event_loop()
    try:
        config = Config(app=_app, http="h11", lifespan="off")
        config.load()
        proto = H11Protocol(config=config, server_state=ServerState(), app_state={}, _loop=loop)
        # attributes read by the subclass: the loop, the h11 connection and its buffered bytes
        assert proto.loop is loop
        assert isinstance(proto.conn, h11.Connection) and proto.conn.their_state is h11.IDLE
        pending = proto.conn.trailing_data
        assert isinstance(pending, tuple) and isinstance(pending[0], bytes | bytearray)
    finally:
        loop.close()


def test_the_subclass_builds_on_the_installed_uvicorn() -> None:
    cls = header_timeout_protocol(1.5)
    assert issubclass(cls, H11Protocol) and cls.header_timeout_s == 1.5
    for name in OVERRIDDEN:
        assert name in vars(cls), name


if __name__ == "__main__":
    raise SystemExit(pytest.main([__file__]))
