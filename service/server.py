"""The uvicorn server of the service: the h11 protocol with a request-head deadline and size limit, the worker
supervisor over per-worker ``SO_REUSEPORT`` sockets, and the uvicorn options of the settings.

    from service.config import Settings
    from service.server import serve
    serve(Settings(artifact="artifacts/default"))      # what ``dme serve`` (service/cli.py) runs

Built on uvicorn's private ``uvicorn.protocols.http.h11_impl.H11Protocol`` (the range it is pinned to is in
pyproject.toml; ``tests/service/test_uvicorn_private_api.py`` fails when the names it uses move).

Connection limits (uvicorn 0.58 over h11; uvicorn itself has no header-read timeout):

* ``DME_HEADER_TIMEOUT_S`` (10 s): a new connection must send a whole request head (request line and headers)
  within this many seconds, a kept-alive one within this many seconds of the head's first byte; else it is
  closed — with a 408 when part of a head arrived (slowloris), silently when nothing did. Implemented here
  (:func:`header_timeout_protocol`).
* ``DME_BODY_TIMEOUT_S`` (30 s, in the app): the body must arrive whole within it, else 408.
* keep-alive: an idle connection after a response is closed after ``TIMEOUT_KEEP_ALIVE_S`` (5 s).
* a request head (request line and headers) over ``MAX_HEAD_BYTES`` (16 KiB): 400 at once, whether it arrives
  in pieces or in one read (h11's own limit only bounds an *incomplete* head).
* shutdown (SIGTERM): stop accepting, close idle connections, then wait at most ``GRACEFUL_SHUTDOWN_S`` for
  in-flight requests before cancelling them.
* several workers (``DME_WORKERS`` > 1): each worker listens on its own socket bound with ``SO_REUSEPORT``
  (:class:`ReusePortListener`), so the kernel spreads new connections over the workers by their addresses (on
  uvicorn's shared socket, whichever worker wakes first accepts a whole burst of them). Without ``SO_REUSEPORT``
  (or with port 0) the shared socket is used. The supervisor also creates the workers'
  ``PROMETHEUS_MULTIPROC_DIR`` (:func:`multiprocess_metrics_dir`), so ``/metrics`` sums over them.
* Not set: ``limit_concurrency`` (it counts open connections, so stalled clients would turn healthy requests
  into 503s) — cap connections per client in a reverse proxy in front of the service.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import shutil
import socket
import sys
import tempfile
from collections.abc import Iterator
from typing import Any

TIMEOUT_KEEP_ALIVE_S = 5
GRACEFUL_SHUTDOWN_S = 30
HEADER_TIMEOUT_S = 10.0  # default when the settings have no header_timeout_s
MAX_HEAD_BYTES = 16 * 1024  # h11's default max_incomplete_event_size, now enforced on whole heads too


def head_too_large(buffered: bytes, limit: int = MAX_HEAD_BYTES) -> bool:
    """Whether the request head at the start of ``buffered`` is (or, still incomplete, already is) over ``limit``
    bytes, its blank line included."""
    end = buffered.find(b"\r\n\r\n", 0, limit + 1)
    return (end < 0 and len(buffered) > limit) or end + 4 > limit


def header_timeout_protocol(timeout_s: float) -> type[asyncio.Protocol]:
    """uvicorn's h11 protocol with a deadline for each request head (see the module docstring)."""
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class HeaderTimeoutH11Protocol(H11Protocol):
        header_timeout_s = timeout_s
        _head_timer: asyncio.TimerHandle | None = None

        def _arm(self) -> None:
            self._disarm()
            self._head_timer = self.loop.call_later(self.header_timeout_s, self._head_timed_out)

        def _disarm(self) -> None:
            if self._head_timer is not None:
                self._head_timer.cancel()
                self._head_timer = None

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            self._arm()

        def data_received(self, data: bytes) -> None:
            if self.conn.their_state is h11.IDLE:
                if self._head_timer is None:
                    self._arm()  # the first bytes of the next head on a kept-alive connection
                pending = self.conn.trailing_data[0]
                if head_too_large(bytes(pending) + data if pending else data):
                    self._refuse_head()
                    return
            super().data_received(data)

        def handle_events(self) -> None:
            super().handle_events()
            if self.conn.their_state is not h11.IDLE:  # a whole head arrived (or the connection failed)
                self._disarm()

        def on_response_complete(self) -> None:
            pending = self.conn.trailing_data[0]  # a pipelined next head, parsed by super() below
            if pending and not self.transport.is_closing() and head_too_large(bytes(pending)):
                self._refuse_head()
                return
            super().on_response_complete()  # idle now: uvicorn's keep-alive timeout applies
            if not self.transport.is_closing() and self.conn.their_state is h11.IDLE and self.conn.trailing_data[0]:
                self._arm()  # part of a pipelined head is already buffered

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            super().connection_lost(exc)

        def _refuse_head(self) -> None:
            self._disarm()
            msg = f"request head (request line and headers) larger than {MAX_HEAD_BYTES} bytes".encode()
            self.transport.write(
                b"HTTP/1.1 400 Bad Request\r\ncontent-type: text/plain; charset=utf-8\r\n"
                b"connection: close\r\ncontent-length: " + str(len(msg)).encode() + b"\r\n\r\n" + msg
            )
            self.transport.close()

        def _head_timed_out(self) -> None:
            self._head_timer = None
            if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
                return
            if self.conn.trailing_data[0]:  # part of a head arrived: tell the client why
                msg = f"request head not received within {self.header_timeout_s:g} s".encode()
                self.transport.write(
                    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\n"
                    b"connection: close\r\ncontent-length: " + str(len(msg)).encode() + b"\r\n\r\n" + msg
                )
            self.logger.debug("closing a connection: no request head within %s s", self.header_timeout_s)
            self.transport.close()

    return HeaderTimeoutH11Protocol


STARTUP_FAILURE = 3  # uvicorn's exit code for a worker that cannot start: the supervisor stops, no restart loop


def bind_reuseport(host: str, port: int) -> socket.socket:
    """A TCP socket bound to (host, port) with ``SO_REUSEADDR`` and ``SO_REUSEPORT`` (not listening yet)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    return sock


def _worker_listener(host: str, port: int) -> socket.socket:
    """Unpickled in each spawned worker: its own ``SO_REUSEPORT`` socket (a failure ends the worker as a startup
    failure, so the supervisor stops instead of restarting it forever)."""
    try:
        return bind_reuseport(host, port)
    except OSError as exc:
        logging.getLogger("uvicorn.error").error("worker cannot listen on %s:%s: %s", host, port, exc)
        sys.exit(STARTUP_FAILURE)


class ReusePortListener:
    """Stands in for the listening socket uvicorn's supervisor hands to each worker process: pickled to the
    spawned worker as "bind a new ``SO_REUSEPORT`` socket there", so every worker has its own listen queue and
    the kernel balances connections between them (see the module docstring)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port

    def __reduce__(self) -> tuple[Any, tuple[str, int]]:
        return _worker_listener, (self.host, self.port)


def reuseport_supported(port: int) -> bool:
    return hasattr(socket, "SO_REUSEPORT") and port != 0


def serve_workers(app: str, workers: int, options: dict[str, Any]) -> None:
    """uvicorn's multi-process supervisor over per-worker ``SO_REUSEPORT`` sockets. The supervisor itself holds
    one bound (never listening) socket of the group: it reserves the port across worker restarts and fails
    fast, with the reason, when the port is taken."""
    import uvicorn
    from uvicorn.supervisors import Multiprocess

    config = uvicorn.Config(app, factory=True, workers=workers, **options)
    try:
        reserve = bind_reuseport(config.host, config.port)
    except OSError as exc:
        logging.getLogger("uvicorn.error").error("cannot listen on %s:%s: %s", config.host, config.port, exc)
        raise SystemExit(STARTUP_FAILURE) from exc
    logging.getLogger("uvicorn.error").info(
        "Uvicorn running on http://%s:%d with %d workers, one SO_REUSEPORT socket each", config.host, config.port,
        workers,
    )  # fmt: skip
    try:
        Multiprocess(config, sockets=[ReusePortListener(config.host, config.port)]).run()  # type: ignore[list-item]
    except KeyboardInterrupt:
        pass
    finally:
        reserve.close()


def __getattr__(name: str) -> Any:
    """``service.cli:EnvHeaderTimeoutProtocol`` — the protocol class built in each worker process of a
    multi-worker server from its ``DME_HEADER_TIMEOUT_S`` (uvicorn imports it by name there; a class made by
    :func:`header_timeout_protocol` cannot be pickled to a spawned worker)."""
    if name == "EnvHeaderTimeoutProtocol":
        from service.config import Settings

        return header_timeout_protocol(Settings().header_timeout_s)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def uvicorn_options(settings: Any) -> dict[str, Any]:
    """Keyword arguments of ``uvicorn.run`` for these settings (listen address, logging, connection limits)."""
    return {
        "host": settings.host,
        "port": settings.port,
        "log_level": settings.log_level,
        "access_log": False,
        "loop": "auto",  # uvloop (a dependency) where installed: p99 under load 45–48 ms vs 73–159 ms (asyncio)
        "http": header_timeout_protocol(float(getattr(settings, "header_timeout_s", HEADER_TIMEOUT_S))),
        "timeout_keep_alive": TIMEOUT_KEEP_ALIVE_S,
        "timeout_graceful_shutdown": GRACEFUL_SHUTDOWN_S,
    }


def serve(settings: Any, overrides: dict[str, Any] | None = None) -> None:
    """Run the service with uvicorn until it is stopped: in this process when ``settings.workers`` is 1, else
    under the supervisor (each worker builds the app from ``DME_*`` variables, so ``overrides``, the command-line
    settings, are exported there first)."""
    import uvicorn

    from service.main import configure_logging, create_app

    options = uvicorn_options(settings)
    if settings.workers == 1:
        configure_logging(settings.log_level)  # the dme log and access lines, with request ids
        uvicorn.run(create_app(settings), **options)
        return
    for key, value in (overrides or {}).items():
        os.environ[f"DME_{key.upper()}"] = str(value)
    options["http"] = f"{__name__}:EnvHeaderTimeoutProtocol"
    with multiprocess_metrics_dir():
        if reuseport_supported(settings.port):
            serve_workers("service.main:app_from_env", settings.workers, options)
        else:
            uvicorn.run("service.main:app_from_env", factory=True, workers=settings.workers, **options)


@contextlib.contextmanager
def multiprocess_metrics_dir() -> Iterator[str]:
    """``PROMETHEUS_MULTIPROC_DIR`` for the workers (set before they are spawned, so ``/metrics`` sums over all of
    them; see :mod:`service.metrics`): a fresh temporary directory, removed on exit, unless one is already set."""
    from service.metrics import MULTIPROC_ENV, multiprocess_dir

    given = multiprocess_dir()
    if given is not None:
        yield given
        return
    path = tempfile.mkdtemp(prefix="dme-metrics-")
    os.environ[MULTIPROC_ENV] = path
    try:
        yield path
    finally:
        os.environ.pop(MULTIPROC_ENV, None)
        shutil.rmtree(path, ignore_errors=True)
