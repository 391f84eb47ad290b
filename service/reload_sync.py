"""Reloads that reach every worker of ``dme serve --workers N``: a published-artifact file all workers follow.

With several workers the workers share a state directory: ``reload/`` in the private per-run
``PROMETHEUS_MULTIPROC_DIR`` the supervisor creates before it spawns them and removes when it exits
(service/server.py), or ``DME_RELOAD_DIR`` when set (:func:`state_dir`). In it:

* ``published.json`` — ``{"seq", "artifact", "version", "by", "supervisor", "utc"}``: the artifact every worker
  must serve, written whole (temporary file + ``os.replace``) by the worker that answered
  ``POST /v1/admin/reload``; a record of another supervisor (a directory left by an earlier run) is ignored;
* ``worker-<pid>.json`` — each worker's acknowledgement: the ``seq`` it has acted on, the version it serves,
  and the error when it could not load the published artifact;
* ``reload.lock`` — ``flock``-ed by a reload in progress, so reloads sent to two workers at once run one after
  the other.

A reload: the answering worker loads and swaps the new artifact itself (refused → 422, nothing published), then
publishes it, then waits until every worker (``DME_WORKERS`` live acknowledgements) has acted on that ``seq``;
its answer lists each worker's version, so when it returns every worker serves the new one. Each worker follows
the file on a cheap timer (a ``stat`` every ``DME_RELOAD_POLL_S``, 0.2 s): a new ``seq`` naming another version
is loaded beside the old one and swapped in one reference assignment (:class:`service.state.ArtifactHolder`);
requests in flight finish on the generation they started with. A worker that starts (or is restarted by the
supervisor) after a reload serves the published artifact, not the one it was started with.

One worker (neither directory set): none of this; the reload is the worker's own, as before.

Run the tests: ``pytest tests/service/test_reload_sync.py``.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import errno
import fcntl
import json
import logging
import os
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger("dme.service")

RELOAD_DIR_ENV = "DME_RELOAD_DIR"
PUBLISHED = "published.json"
LOCK = "reload.lock"


def state_dir() -> Path | None:
    """The shared state directory of this server's workers (created), or None (a single worker): ``DME_RELOAD_DIR``
    when set, else ``reload/`` in the supervisor's per-run ``PROMETHEUS_MULTIPROC_DIR`` (service.metrics)."""
    from service.metrics import multiprocess_dir

    value = os.environ.get(RELOAD_DIR_ENV)
    metrics = multiprocess_dir()
    if value:
        path = Path(value)
    elif metrics:
        path = Path(metrics) / "reload"  # prometheus-client reads only the *.db files at the top: no clash
    else:
        return None
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    return path


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, path)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass(frozen=True)
class Published:
    seq: int
    artifact: str
    version: str


class ReloadSync:
    """One worker's side of the shared state (see the module docstring)."""

    def __init__(self, directory: Path, pid: int | None = None, supervisor: int | None = None) -> None:
        self.dir = directory
        self.pid = pid or os.getpid()
        self.supervisor = supervisor or os.getppid()
        self.seen_seq = 0
        self._stat: tuple[int, int, int] | None = None

    # ---- the published artifact -----------------------------------------------------------------------
    def published(self) -> Published | None:
        doc = _read_json(self.dir / PUBLISHED)
        if doc is None:
            return None
        try:
            if int(doc["supervisor"]) != self.supervisor:  # left by another server run
                return None
            return Published(int(doc["seq"]), str(doc["artifact"]), str(doc["version"]))
        except (KeyError, TypeError, ValueError):
            return None

    def publish(self, artifact: Path | str, version: str) -> int:
        """Make ``artifact`` (``version``) the one every worker serves; returns its ``seq``. Call it holding
        :meth:`lock`."""
        current = self.published()
        seq = (current.seq if current else 0) + 1
        doc = {
            "seq": seq,
            "artifact": str(artifact),
            "version": version,
            "by": self.pid,
            "supervisor": self.supervisor,
            "utc": dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds"),
        }
        _write_json(self.dir / PUBLISHED, doc)
        return seq

    def changed(self) -> bool:
        """Whether ``published.json`` changed since the last call (one ``stat``)."""
        try:
            st = os.stat(self.dir / PUBLISHED)
        except FileNotFoundError:
            return False
        key = (st.st_ino, st.st_mtime_ns, st.st_size)
        if key == self._stat:
            return False
        self._stat = key
        return True

    # ---- acknowledgements ------------------------------------------------------------------------------
    def acknowledge(self, seq: int, version: str | None, error: str | None = None) -> None:
        self.seen_seq = max(self.seen_seq, seq)
        doc = {"pid": self.pid, "supervisor": self.supervisor, "seq": self.seen_seq, "version": version, "error": error}
        _write_json(self.dir / f"worker-{self.pid}.json", doc)

    def acknowledgements(self) -> dict[int, dict[str, Any]]:
        """pid → acknowledgement of every live worker (files of dead workers are removed)."""
        out: dict[int, dict[str, Any]] = {}
        for path in self.dir.glob("worker-*.json"):
            doc = _read_json(path)
            if doc is None or not isinstance(doc.get("pid"), int) or doc.get("supervisor") != self.supervisor:
                continue
            if not _alive(doc["pid"]):
                path.unlink(missing_ok=True)
                continue
            out[doc["pid"]] = doc
        return out

    async def wait_for(self, seq: int, workers: int, timeout_s: float) -> dict[int, dict[str, Any]]:
        """The acknowledgements once ``workers`` live workers have acted on ``seq`` (or at the timeout)."""
        deadline = time.monotonic() + timeout_s
        while True:
            acks = self.acknowledgements()
            if sum(a.get("seq", 0) >= seq for a in acks.values()) >= workers or time.monotonic() > deadline:
                return acks
            await asyncio.sleep(0.02)

    # ---- the cross-process lock ------------------------------------------------------------------------
    @contextlib.asynccontextmanager
    async def lock(self, timeout_s: float) -> Any:
        """Hold ``reload.lock`` (other workers' reloads wait); ``TimeoutError`` after ``timeout_s``."""
        fd = os.open(self.dir / LOCK, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            deadline = time.monotonic() + timeout_s
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except OSError as exc:
                    if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN) or time.monotonic() > deadline:
                        raise TimeoutError("another reload is in progress") from None
                await asyncio.sleep(0.05)
            try:
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    # ---- following the published artifact ---------------------------------------------------------------
    async def follow(
        self,
        current_version: Callable[[], str | None],
        reload: Callable[[str], Awaitable[str]],
        poll_s: float,
    ) -> None:
        """Run until cancelled: on a new ``seq`` naming another version than ``current_version()``, ``await
        reload(path)`` (returns the version now served); acknowledge every ``seq`` acted on."""
        while True:
            if self.changed():
                pub = self.published()
                if pub is not None and pub.seq > self.seen_seq:
                    version, error = current_version(), None
                    if version != pub.version:
                        try:
                            version = await reload(pub.artifact)
                            log.info("followed published artifact %s (seq %d)", version, pub.seq)
                        except Exception as exc:  # keep serving the old one; the reload's answer names why
                            error = f"{type(exc).__name__}: {exc}"
                            log.error("could not load the published artifact %s: %s", pub.artifact, error)
                    self.acknowledge(pub.seq, version, error)
            await asyncio.sleep(poll_s)
