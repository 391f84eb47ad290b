"""Sync and async clients for the DME inference service.

    from dme_client import DMEClient
    with DMEClient("http://localhost:8000") as c:
        r = c.infer("scene.ply", "Pull the handle")          # whole scene → segment → trajectory
        print(r.steps[0].best.waypoints_scene.positions)
        p = c.infer_part(part_points, "Pull the handle", k=3)  # (N,3) numpy array in the part frame

Clouds go as binary bodies: a numpy array as raw little-endian float32, a file with its own content type
(PLY, PCD, .npy, XYZ). Connection errors, 503 and 429 are retried with exponential back-off (or the server's
``Retry-After``); any other error status raises a typed :class:`~dme_client.errors.DMEServerError` carrying the
server's message, a read timeout :class:`~dme_client.errors.DMETimeoutError`.

The two clients share everything but the I/O (:class:`_Base`: request building, retry decisions, parsing).
"""

from __future__ import annotations

import asyncio
import datetime as dt
import email.utils
import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from dme_client.errors import DMEConnectionError, DMETimeoutError, PoorFitError, error_for
from dme_client.models import IndexInfo, LibraryTrajectory, PartResult, ReloadResult, SceneResult

Cloud = np.ndarray | str | Path | bytes
_EXT_TYPES = {
    ".ply": "model/ply",
    ".pcd": "application/x-pcd",
    ".npy": "application/x-npy",
    ".xyz": "text/plain",
    ".txt": "text/plain",
    ".csv": "text/plain",
    ".raw": "application/octet-stream",
    ".bin": "application/octet-stream",
    ".f32": "application/octet-stream",
}
_FORMAT_TYPES = {
    "raw": "application/octet-stream",
    "npy": "application/x-npy",
    "ply": "model/ply",
    "pcd": "application/x-pcd",
    "xyz": "text/plain",
}
RETRY_STATUS = frozenset({429, 503})


def encode_cloud(cloud: Cloud, format: str | None = None) -> tuple[bytes, str]:
    """(body, content type) of a numpy (N,3) array, a point-cloud file path or raw bytes (``format`` names it)."""
    if isinstance(cloud, np.ndarray):
        arr = np.ascontiguousarray(cloud, dtype="<f4")
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"points: shape {cloud.shape} is not (N, 3)")
        return arr.tobytes(), "application/octet-stream"
    if isinstance(cloud, str | Path):
        path = Path(cloud)
        ctype = _FORMAT_TYPES[format] if format else _EXT_TYPES.get(path.suffix.lower())
        if ctype is None:
            raise ValueError(f"{path}: unknown extension; pass format= one of {', '.join(_FORMAT_TYPES)}")
        return path.read_bytes(), ctype
    if isinstance(cloud, bytes | bytearray | memoryview):
        if format is None:
            raise ValueError("raw bytes need format= (raw, npy, ply, pcd or xyz)")
        return bytes(cloud), _FORMAT_TYPES[format]
    raise TypeError(f"expected a numpy array, a path or bytes, got {type(cloud).__name__}")


def _params(
    instruction: str | None,
    steps: Sequence[str] | None,
    k: int,
    frame: np.ndarray | None = None,
    sensor_origin: Sequence[float] | None = None,
) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = [("k", str(int(k)))]
    if steps:
        out += [("step", s) for s in steps]
    elif instruction is not None:
        out.append(("instruction", instruction))
    if frame is not None:
        out.append(("frame", ",".join(repr(float(v)) for v in np.asarray(frame, float).reshape(-1))))
    if sensor_origin is not None:
        out.append(("sensor_origin", ",".join(repr(float(v)) for v in sensor_origin)))
    return out


def _weights(lang_fusion: float | None, motion_intent: float | None) -> list[tuple[str, str]]:
    """The retrieval's re-scoring weights a request asks for (none: the server's defaults)."""
    named = (("lang_fusion", lang_fusion), ("motion_intent", motion_intent))
    return [(name, repr(float(w))) for name, w in named if w is not None]


@dataclass(frozen=True)
class SensorOptions:
    """How the scene cloud's frame relates to a z-up one (the server's ``frame_convention``, ``T_world_sensor``,
    ``up``) and the ``frame_id`` to echo; the answer comes back in the cloud's own frame."""

    frame_convention: str | None = None  # "z_up" | "optical"
    T_world_sensor: np.ndarray | None = None  # 4×4
    up: Sequence[float] | None = None
    frame_id: str | None = None

    def params(self) -> list[tuple[str, str]]:
        out: list[tuple[str, str]] = []
        if self.frame_convention is not None:
            out.append(("frame_convention", self.frame_convention))
        if self.T_world_sensor is not None:
            out.append(("T_world_sensor", ",".join(repr(float(v)) for v in np.asarray(self.T_world_sensor).ravel())))
        if self.up is not None:
            out.append(("up", ",".join(repr(float(v)) for v in self.up)))
        if self.frame_id is not None:
            out.append(("frame_id", self.frame_id))
        return out


@dataclass(frozen=True)
class _Req:
    method: str
    url: str
    params: list[tuple[str, str]] | None = None
    content: bytes | None = None
    json: Any = None
    headers: dict[str, str] | None = None
    admin: bool = False


def _detail(resp: httpx.Response) -> str:
    try:
        body = resp.json()
        detail = body.get("detail", body) if isinstance(body, dict) else body
        return detail if isinstance(detail, str) else str(detail)
    except ValueError:
        return resp.text or resp.reason_phrase


def retry_after_s(resp: httpx.Response, now: float | None = None) -> float | None:
    """Seconds asked for by a ``Retry-After`` header (delta-seconds or an HTTP date); None without a valid one."""
    value = resp.headers.get("retry-after", "").strip()
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.UTC)
    return max(0.0, when.timestamp() - (time.time() if now is None else now))


def result_of(resp: httpx.Response) -> Any:
    """The decoded body of a success, or the typed :class:`~dme_client.errors.DMEServerError` of an error status."""
    if resp.status_code >= 400:
        raise error_for(resp.status_code, _detail(resp), retry_after_s(resp))
    if resp.headers.get("content-type", "").startswith("application/json"):
        return resp.json()
    return resp.text


# transport errors that never succeed on a retry (a bad URL, a request httpx cannot send)
_FATAL = (httpx.UnsupportedProtocol, httpx.LocalProtocolError, httpx.ProxyError)


class _Base:
    """Everything but the I/O: settings, request building, retry decisions, response parsing."""

    def __init__(
        self,
        base_url: str = "http://localhost:8000",
        api_key: str | None = None,
        admin_api_key: str | None = None,
        timeout: float = 30.0,
        retries: int = 3,
        backoff_s: float = 0.2,
        max_retry_after_s: float = 30.0,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key
        self.admin_api_key = admin_api_key
        self.timeout = timeout
        self.retries = retries
        self.backoff_s = backoff_s
        self.max_retry_after_s = max_retry_after_s

    def _request_kwargs(self, req: _Req) -> dict[str, Any]:
        headers = dict(req.headers or {})
        key = self.admin_api_key if req.admin else self.api_key
        if key:
            headers["X-API-Key"] = key
        return {
            "method": req.method, "url": req.url, "params": req.params, "content": req.content, "json": req.json,
            "headers": headers,
        }  # fmt: skip

    def _retry_delay(self, attempt: int, outcome: httpx.Response | httpx.TransportError) -> float | None:
        """Seconds to wait before attempt ``attempt + 1``, or None when ``outcome`` (a response) is final.

        Retried: connection failures (refused, reset, connect/pool timeout) and 503/429 — with exponential
        back-off, or the server's ``Retry-After`` when longer (not retried when that exceeds
        ``max_retry_after_s``). Raises :class:`DMETimeoutError` on a read/write timeout (never retried) and
        :class:`DMEConnectionError` once the retries are spent."""
        backoff = self.backoff_s * 2**attempt
        if isinstance(outcome, httpx.Response):
            if outcome.status_code not in RETRY_STATUS or attempt >= self.retries:
                return None
            wait = retry_after_s(outcome)
            if wait is None:
                return backoff
            return max(backoff, wait) if wait <= self.max_retry_after_s else None
        if isinstance(outcome, httpx.ReadTimeout | httpx.WriteTimeout):
            raise DMETimeoutError(f"{self.base_url}: no answer within {self.timeout} s ({outcome})") from outcome
        if isinstance(outcome, _FATAL) or attempt >= self.retries:
            raise DMEConnectionError(f"{self.base_url}: {outcome}") from outcome
        return backoff

    # request builders and response parsers shared by both clients
    @staticmethod
    def _infer_part(
        cloud: Cloud,
        instruction: str,
        k: int,
        frame: np.ndarray | None,
        format: str | None,
        lang_fusion: float | None = None,
        motion_intent: float | None = None,
    ) -> _Req:
        body, ctype = encode_cloud(cloud, format)
        params = _params(instruction, None, k, frame) + _weights(lang_fusion, motion_intent)
        return _Req("POST", "/v1/infer/part", params, body, None, {"Content-Type": ctype})

    @staticmethod
    def _infer(
        cloud: Cloud,
        instruction: str | Sequence[str],
        k: int,
        sensor_origin: Sequence[float] | None,
        format: str | None,
        sensor: SensorOptions | None = None,
        refine: str | None = None,
        lang_fusion: float | None = None,
        motion_intent: float | None = None,
    ) -> _Req:
        body, ctype = encode_cloud(cloud, format)
        steps = None if isinstance(instruction, str) else list(instruction)
        single = instruction if isinstance(instruction, str) else None
        params = _params(single, steps, k, None, sensor_origin) + (sensor.params() if sensor else [])
        if refine is not None:
            params.append(("refine", refine))
        params += _weights(lang_fusion, motion_intent)
        return _Req("POST", "/v1/infer", params, body, None, {"Content-Type": ctype})

    @staticmethod
    def _check_fit(result: SceneResult, min_fitness: float | None) -> SceneResult:
        """``result``, unless a step's best trajectory fits worse than ``min_fitness`` (:class:`PoorFitError`)."""
        if min_fitness is None:
            return result
        for n, step in enumerate(result.steps):
            fit = step.best.fit if step.trajectories else None
            fitness = None if fit is None else fit.fitness
            if fitness is None or fitness < min_fitness:
                raise PoorFitError(n, step.instruction, fitness, min_fitness, result)
        return result

    @staticmethod
    def _trajectory(trajectory_id: int) -> _Req:
        return _Req("GET", f"/v1/trajectories/{int(trajectory_id)}")

    @staticmethod
    def _reload(artifact: str | None) -> _Req:
        return _Req("POST", "/v1/admin/reload", json={} if artifact is None else {"artifact": artifact}, admin=True)

    _INDEX = _Req("GET", "/v1/index")
    _HEALTH = _Req("GET", "/healthz")
    _READY = _Req("GET", "/readyz")
    _METRICS = _Req("GET", "/metrics")

    @staticmethod
    def _is_ready(resp: httpx.Response) -> bool:
        try:
            return resp.status_code == 200 and bool(resp.json().get("ready"))
        except (ValueError, AttributeError):
            return False

    def _not_ready(self, timeout_s: float) -> TimeoutError:
        return TimeoutError(f"{self.base_url} not ready after {timeout_s} s")


class DMEClient(_Base):
    """Blocking client. Use as a context manager or call :meth:`close`."""

    def __init__(
        self, base_url: str = "http://localhost:8000", transport: httpx.BaseTransport | None = None, **kw: Any
    ):
        super().__init__(base_url, **kw)
        self._http = httpx.Client(base_url=self.base_url, timeout=self.timeout, transport=transport)

    def __enter__(self) -> DMEClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def _send(self, req: _Req) -> Any:
        for attempt in itertools.count():
            outcome: httpx.Response | httpx.TransportError
            try:
                outcome = self._http.request(**self._request_kwargs(req))
            except httpx.TransportError as exc:
                outcome = exc
            delay = self._retry_delay(attempt, outcome)
            if delay is None:
                return result_of(outcome)  # type: ignore[arg-type]  # a response: transport errors raised above
            time.sleep(delay)

    def infer_part(
        self,
        points: Cloud,
        instruction: str,
        k: int = 1,
        frame: np.ndarray | None = None,
        format: str | None = None,
        lang_fusion: float | None = None,
        motion_intent: float | None = None,
    ) -> PartResult:
        """Trajectories for a pre-segmented part (points in its part frame); ``frame`` = T_scene_part;
        ``lang_fusion``: the weight of the language similarity to the library instructions, ``motion_intent`` that
        of the motion-intent term (default: the server's, each)."""
        req = self._infer_part(points, instruction, k, frame, format, lang_fusion, motion_intent)
        return PartResult.from_json(self._send(req))

    def infer(
        self,
        scene: Cloud,
        instruction: str | Sequence[str],
        k: int = 1,
        sensor_origin: Sequence[float] | None = None,
        format: str | None = None,
        sensor: SensorOptions | None = None,
        refine: str | None = None,
        min_fitness: float | None = None,
        lang_fusion: float | None = None,
        motion_intent: float | None = None,
    ) -> SceneResult:
        """Segment the scene and retrieve trajectories; a list of instructions is a manual (one step each).
        ``refine``: "icp" or "none" (default: the server's); ``min_fitness``: raise :class:`PoorFitError` when a
        step's best trajectory fits the observed part worse (its ``fit.fitness``, 0..1) instead of returning it;
        ``lang_fusion``: the weight of the language similarity to the library instructions, ``motion_intent`` that
        of the motion-intent term (default: the server's, each)."""
        req = self._infer(scene, instruction, k, sensor_origin, format, sensor, refine, lang_fusion, motion_intent)
        return self._check_fit(SceneResult.from_json(self._send(req)), min_fitness)

    def trajectory(self, trajectory_id: int) -> LibraryTrajectory:
        return LibraryTrajectory.from_json(self._send(self._trajectory(trajectory_id)))

    def index(self) -> IndexInfo:
        return IndexInfo.from_json(self._send(self._INDEX))

    def health(self) -> bool:
        return self._send(self._HEALTH).get("status") == "ok"

    def ready(self) -> bool:
        """One /readyz probe, no retries: False while loading or unreachable."""
        try:
            return self._is_ready(self._http.get(self._READY.url))
        except httpx.TransportError:
            return False

    def wait_ready(self, timeout_s: float = 60.0, poll_s: float = 0.25) -> None:
        """Block until /readyz says ready (raises TimeoutError)."""
        deadline = time.monotonic() + timeout_s
        while not self.ready():
            if time.monotonic() >= deadline:
                raise self._not_ready(timeout_s)
            time.sleep(poll_s)

    def metrics(self) -> str:
        return str(self._send(self._METRICS))

    def reload(self, artifact: str | None = None) -> ReloadResult:
        return ReloadResult.from_json(self._send(self._reload(artifact)))


class AsyncDMEClient(_Base):
    """asyncio client with the same methods as :class:`DMEClient` (awaitable)."""

    def __init__(
        self, base_url: str = "http://localhost:8000", transport: httpx.AsyncBaseTransport | None = None, **kw: Any
    ) -> None:
        limits = kw.pop("limits", None)
        super().__init__(base_url, **kw)
        self._http = httpx.AsyncClient(
            base_url=self.base_url,
            timeout=self.timeout,
            limits=limits or httpx.Limits(max_connections=100),
            transport=transport,
        )

    async def __aenter__(self) -> AsyncDMEClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self._http.aclose()

    async def _send(self, req: _Req) -> Any:
        for attempt in itertools.count():
            outcome: httpx.Response | httpx.TransportError
            try:
                outcome = await self._http.request(**self._request_kwargs(req))
            except httpx.TransportError as exc:
                outcome = exc
            delay = self._retry_delay(attempt, outcome)
            if delay is None:
                return result_of(outcome)  # type: ignore[arg-type]  # a response: transport errors raised above
            await asyncio.sleep(delay)

    async def infer_part(
        self,
        points: Cloud,
        instruction: str,
        k: int = 1,
        frame: np.ndarray | None = None,
        format: str | None = None,
        lang_fusion: float | None = None,
        motion_intent: float | None = None,
    ) -> PartResult:
        req = self._infer_part(points, instruction, k, frame, format, lang_fusion, motion_intent)
        return PartResult.from_json(await self._send(req))

    async def infer(
        self,
        scene: Cloud,
        instruction: str | Sequence[str],
        k: int = 1,
        sensor_origin: Sequence[float] | None = None,
        format: str | None = None,
        sensor: SensorOptions | None = None,
        refine: str | None = None,
        min_fitness: float | None = None,
        lang_fusion: float | None = None,
        motion_intent: float | None = None,
    ) -> SceneResult:
        req = self._infer(scene, instruction, k, sensor_origin, format, sensor, refine, lang_fusion, motion_intent)
        return self._check_fit(SceneResult.from_json(await self._send(req)), min_fitness)

    async def trajectory(self, trajectory_id: int) -> LibraryTrajectory:
        return LibraryTrajectory.from_json(await self._send(self._trajectory(trajectory_id)))

    async def index(self) -> IndexInfo:
        return IndexInfo.from_json(await self._send(self._INDEX))

    async def health(self) -> bool:
        return (await self._send(self._HEALTH)).get("status") == "ok"

    async def ready(self) -> bool:
        try:
            return self._is_ready(await self._http.get(self._READY.url))
        except httpx.TransportError:
            return False

    async def wait_ready(self, timeout_s: float = 60.0, poll_s: float = 0.25) -> None:
        deadline = time.monotonic() + timeout_s
        while not await self.ready():
            if time.monotonic() >= deadline:
                raise self._not_ready(timeout_s)
            await asyncio.sleep(poll_s)

    async def metrics(self) -> str:
        return str(await self._send(self._METRICS))

    async def reload(self, artifact: str | None = None) -> ReloadResult:
        return ReloadResult.from_json(await self._send(self._reload(artifact)))
