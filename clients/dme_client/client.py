"""Sync and async clients for the DME inference service.

    from dme_client import DMEClient
    with DMEClient("http://localhost:8000") as c:
        r = c.infer("scene.ply", "Pull the handle")          # whole scene → segment → trajectory
        print(r.steps[0].best.waypoints_scene.positions)
        p = c.infer_part(part_points, "Pull the handle", k=3)  # (N,3) numpy array in the part frame

Clouds go as binary bodies: a numpy array as raw little-endian float32, a file with its own content type
(PLY, PCD, .npy, XYZ). Connection errors and 503 are retried with exponential back-off; any other error status
raises a typed :class:`~dme_client.errors.DMEServerError` carrying the server's message.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from dme_client.errors import DMEConnectionError, ServiceUnavailableError, error_for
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
RETRY_STATUS = frozenset({503})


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


class _Base:
    def __init__(
        self,
        base_url: str = "http://localhost:8000",
        api_key: str | None = None,
        admin_api_key: str | None = None,
        timeout: float = 30.0,
        retries: int = 3,
        backoff_s: float = 0.2,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key
        self.admin_api_key = admin_api_key
        self.timeout = timeout
        self.retries = retries
        self.backoff_s = backoff_s

    def _headers(self, req: _Req) -> dict[str, str]:
        h = dict(req.headers or {})
        key = self.admin_api_key if req.admin else self.api_key
        if key:
            h["X-API-Key"] = key
        return h

    @staticmethod
    def _result(resp: httpx.Response) -> Any:
        if resp.status_code >= 400:
            raise error_for(resp.status_code, _detail(resp))
        if resp.headers.get("content-type", "").startswith("application/json"):
            return resp.json()
        return resp.text

    # request builders shared by both clients
    @staticmethod
    def _infer_part(cloud: Cloud, instruction: str, k: int, frame: np.ndarray | None, format: str | None) -> _Req:
        body, ctype = encode_cloud(cloud, format)
        return _Req("POST", "/v1/infer/part", _params(instruction, None, k, frame), body, None, {"Content-Type": ctype})

    @staticmethod
    def _infer(
        cloud: Cloud,
        instruction: str | Sequence[str],
        k: int,
        sensor_origin: Sequence[float] | None,
        format: str | None,
    ) -> _Req:
        body, ctype = encode_cloud(cloud, format)
        steps = None if isinstance(instruction, str) else list(instruction)
        single = instruction if isinstance(instruction, str) else None
        params = _params(single, steps, k, None, sensor_origin)
        return _Req("POST", "/v1/infer", params, body, None, {"Content-Type": ctype})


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
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            try:
                resp = self._http.request(
                    req.method, req.url, params=req.params, content=req.content, json=req.json,
                    headers=self._headers(req),
                )  # fmt: skip
            except (httpx.ConnectError, httpx.RemoteProtocolError, httpx.ReadError, httpx.WriteError) as exc:
                last = exc
            else:
                if resp.status_code not in RETRY_STATUS or attempt == self.retries:
                    return self._result(resp)
                last = None
            if attempt < self.retries:
                time.sleep(self.backoff_s * 2**attempt)
        raise DMEConnectionError(f"{self.base_url}: {last}") from last

    def infer_part(
        self, points: Cloud, instruction: str, k: int = 1, frame: np.ndarray | None = None, format: str | None = None
    ) -> PartResult:
        """Trajectories for a pre-segmented part (points in its part frame); ``frame`` = T_scene_part."""
        return PartResult.from_json(self._send(self._infer_part(points, instruction, k, frame, format)))

    def infer(
        self,
        scene: Cloud,
        instruction: str | Sequence[str],
        k: int = 1,
        sensor_origin: Sequence[float] | None = None,
        format: str | None = None,
    ) -> SceneResult:
        """Segment the scene and retrieve trajectories; a list of instructions is a manual (one step each)."""
        return SceneResult.from_json(self._send(self._infer(scene, instruction, k, sensor_origin, format)))

    def trajectory(self, trajectory_id: int) -> LibraryTrajectory:
        return LibraryTrajectory.from_json(self._send(_Req("GET", f"/v1/trajectories/{int(trajectory_id)}")))

    def index(self) -> IndexInfo:
        return IndexInfo.from_json(self._send(_Req("GET", "/v1/index")))

    def health(self) -> bool:
        return self._send(_Req("GET", "/healthz")).get("status") == "ok"

    def ready(self) -> bool:
        try:
            return bool(self._send(_Req("GET", "/readyz")).get("ready"))
        except (DMEConnectionError, ServiceUnavailableError):
            return False

    def wait_ready(self, timeout_s: float = 60.0, poll_s: float = 0.25) -> None:
        """Block until /readyz says ready (raises TimeoutError)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                resp = self._http.get("/readyz")
                if resp.status_code == 200 and resp.json().get("ready"):
                    return
            except httpx.TransportError:
                pass
            time.sleep(poll_s)
        raise TimeoutError(f"{self.base_url} not ready after {timeout_s} s")

    def metrics(self) -> str:
        return str(self._send(_Req("GET", "/metrics")))

    def reload(self, artifact: str | None = None) -> ReloadResult:
        body = {} if artifact is None else {"artifact": artifact}
        return ReloadResult(**self._send(_Req("POST", "/v1/admin/reload", json=body, admin=True)))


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
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            try:
                resp = await self._http.request(
                    req.method, req.url, params=req.params, content=req.content, json=req.json,
                    headers=self._headers(req),
                )  # fmt: skip
            except (httpx.ConnectError, httpx.RemoteProtocolError, httpx.ReadError, httpx.WriteError) as exc:
                last = exc
            else:
                if resp.status_code not in RETRY_STATUS or attempt == self.retries:
                    return self._result(resp)
                last = None
            if attempt < self.retries:
                await asyncio.sleep(self.backoff_s * 2**attempt)
        raise DMEConnectionError(f"{self.base_url}: {last}") from last

    async def infer_part(
        self, points: Cloud, instruction: str, k: int = 1, frame: np.ndarray | None = None, format: str | None = None
    ) -> PartResult:
        return PartResult.from_json(await self._send(self._infer_part(points, instruction, k, frame, format)))

    async def infer(
        self,
        scene: Cloud,
        instruction: str | Sequence[str],
        k: int = 1,
        sensor_origin: Sequence[float] | None = None,
        format: str | None = None,
    ) -> SceneResult:
        return SceneResult.from_json(await self._send(self._infer(scene, instruction, k, sensor_origin, format)))

    async def trajectory(self, trajectory_id: int) -> LibraryTrajectory:
        return LibraryTrajectory.from_json(await self._send(_Req("GET", f"/v1/trajectories/{int(trajectory_id)}")))

    async def index(self) -> IndexInfo:
        return IndexInfo.from_json(await self._send(_Req("GET", "/v1/index")))

    async def health(self) -> bool:
        return (await self._send(_Req("GET", "/healthz"))).get("status") == "ok"

    async def metrics(self) -> str:
        return str(await self._send(_Req("GET", "/metrics")))

    async def reload(self, artifact: str | None = None) -> ReloadResult:
        body = {} if artifact is None else {"artifact": artifact}
        return ReloadResult(**(await self._send(_Req("POST", "/v1/admin/reload", json=body, admin=True))))
