"""Request bodies: size-limited reading, JSON and binary point clouds, query parameters.

Two ways to send a cloud to ``/v1/infer`` and ``/v1/infer/part``:

* JSON (``Content-Type: application/json``)::

      {"points": [[x, y, z], ...], "instruction": "Pull the handle", "k": 3,
       "frame": [[...4×4...]],            # part route: T_scene_part (default identity)
       "steps": ["Open the lid", ...],    # scene route: a manual instead of one instruction
       "sensor_origin": [x, y, z]}        # scene route: camera position (default origin)

* binary — the body is the cloud, everything else in query parameters (``instruction``, repeated ``step``,
  ``k``, ``frame`` = 16 comma-separated numbers row-major, ``sensor_origin`` = 3 numbers, ``format``):

  ====================================================== ==========
  Content-Type                                           format
  ====================================================== ==========
  application/octet-stream, application/x-float32        raw little-endian float32, N×3
  application/x-npy, application/npy                     .npy (no pickle)
  model/ply, application/ply, application/x-ply          PLY (ascii / binary)
  application/x-pcd, model/x-pcd, application/pcd        PCD (ascii / binary)
  text/plain, chemical/x-xyz, text/csv                   XYZ text
  ====================================================== ==========

Errors are :class:`RequestError` with the status to answer and a message saying what to fix.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from starlette.requests import ClientDisconnect, Request

from dme.evaluation.fusion import MAX_LANG_FUSION
from index_builder.motion_intent import MAX_MOTION_INTENT

CONTENT_TYPES: dict[str, str] = {
    "application/octet-stream": "raw",
    "application/x-float32": "raw",
    "application/x-npy": "npy",
    "application/npy": "npy",
    "model/ply": "ply",
    "application/ply": "ply",
    "application/x-ply": "ply",
    "application/x-pcd": "pcd",
    "model/x-pcd": "pcd",
    "application/pcd": "pcd",
    "text/plain": "xyz",
    "chemical/x-xyz": "xyz",
    "text/csv": "xyz",
}
JSON_TYPES = ("application/json",)


class RequestError(Exception):
    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


async def read_body(request: Request, limit: int, timeout_s: float | None = None) -> bytes:
    """The whole body, refusing (413) a declared or actual size over ``limit`` before reading it all, and (408)
    a body not received whole within ``timeout_s`` seconds (a slow or stalled client must not hold the server)."""
    declared = request.headers.get("content-length")
    if declared is not None:
        try:
            n = int(declared)
        except ValueError:
            raise RequestError(400, f"Content-Length {declared!r} is not a number") from None
        if n > limit:
            raise RequestError(
                413, f"request body of {n:,} bytes exceeds the limit of {limit:,} bytes; downsample the cloud"
            )
    chunks: list[bytes] = []

    async def read_all() -> None:
        total = 0
        async for chunk in request.stream():
            total += len(chunk)
            if total > limit:
                raise RequestError(
                    413, f"request body exceeds the limit of {limit:,} bytes; downsample the cloud or send binary"
                )
            chunks.append(chunk)

    try:
        await asyncio.wait_for(read_all(), timeout_s)
    except ClientDisconnect:
        raise RequestError(400, "client disconnected before the body was complete") from None
    except TimeoutError:
        raise RequestError(
            408, f"the request body was not received within {timeout_s:g} s (DME_BODY_TIMEOUT_S); send it at once"
        ) from None
    return b"".join(chunks)


def media_type(request: Request) -> str:
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


@dataclass
class CloudRequest:
    """A parsed inference request."""

    points: np.ndarray  # (N,3) float32
    instructions: list[str]  # one for a single instruction, several for a manual
    k: int
    frame: np.ndarray | None = None  # (4,4) part route
    sensor_origin: np.ndarray | None = None  # (3,) scene route
    payload: str = "json"  # json or the binary format name
    rows: np.ndarray | None = None  # scene route: each point's row in the request (NaN/inf rows dropped); None: all
    frame_id: str | None = None  # echoed in the answer
    frame_convention: str | None = None  # scene route: z_up | optical (service.frames)
    T_world_sensor: np.ndarray | None = None  # scene route: (4,4)
    up: np.ndarray | None = None  # scene route: (3,)
    decode: str | None = None  # argmax | mbr (service.decoding); None: not asked, the server's DME_DECODE applies
    refine: str | None = None  # scene route: none | icp (service.execution); None: the server's DME_REFINE
    lang_fusion: float | None = None  # language-fusion weight (index_builder.language_fusion); None: DME_LANG_FUSION
    motion_intent: float | None = None  # motion-intent weight (index_builder.motion_intent); None: DME_MOTION_INTENT


def parse_points(data: Any, max_points: int, what: str) -> np.ndarray:
    from dme.geometry.pointcloud_io import PointCloudError, validate_point_cloud

    n = len(data) if isinstance(data, list) else None
    if n is not None and n > max_points:
        raise RequestError(413, f"{what}: {n:,} points is more than the limit of {max_points:,}; downsample it")
    try:
        return validate_point_cloud(data, max_points=max_points, what=what)
    except PointCloudError as exc:
        status = 413 if "more than the limit" in str(exc) else 400
        raise RequestError(status, str(exc)) from None


def parse_binary_cloud(body: bytes, fmt: str, max_points: int, drop_nonfinite: bool = False) -> np.ndarray:
    return parse_binary_cloud_rows(body, fmt, max_points, drop_nonfinite)[0]


def parse_binary_cloud_rows(
    body: bytes, fmt: str, max_points: int, drop_nonfinite: bool = False
) -> tuple[np.ndarray, np.ndarray | None]:
    """(points, the row of each in the body or None when none was dropped)."""
    from dme.geometry.pointcloud_io import PointCloudError, load_point_cloud

    try:
        cloud = load_point_cloud(body, format=fmt, max_points=max_points, drop_nonfinite=drop_nonfinite)
    except PointCloudError as exc:
        status = 413 if "limit" in str(exc) else 400
        raise RequestError(status, str(exc)) from None
    return cloud.points, cloud.rows


def finite_rows(data: Any, what: str) -> tuple[Any, np.ndarray | None]:
    """An organised cloud's NaN/inf rows (holes) dropped: (the finite points, their rows) — or the data as it is
    (None) when it is not an N×3 numeric list or has no such row (validation then says what is wrong)."""
    try:
        arr = np.asarray(data, np.float64)
    except (TypeError, ValueError):
        return data, None
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        return data, None
    keep = np.isfinite(arr).all(axis=1)
    if keep.all():
        return arr, None
    if not keep.any():
        raise RequestError(400, f"{what}: all {len(arr):,} points have NaN or infinite coordinates")
    return arr[keep], np.flatnonzero(keep)


def _numbers(value: Any, n: int, name: str) -> np.ndarray:
    if isinstance(value, str):
        try:
            value = [float(v) for v in value.replace(";", ",").split(",") if v.strip()]
        except ValueError:
            raise RequestError(422, f"{name}: expected {n} comma-separated numbers") from None
    try:
        arr = np.asarray(value, np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise RequestError(422, f"{name}: expected {n} numbers") from None
    if arr.size != n:
        raise RequestError(422, f"{name}: expected {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise RequestError(422, f"{name}: contains NaN or infinite values")
    return arr


def parse_frame(value: Any, name: str = "frame") -> np.ndarray:
    T = _numbers(value, 16, name).reshape(4, 4)
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise RequestError(422, f"{name}: the last row of the 4×4 transform must be [0, 0, 0, 1]")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise RequestError(422, f"{name}: the rotation block is not a proper rotation matrix")
    return T


def check_ignored_query(q: Any, cap: int, scene: bool) -> None:
    """With a JSON body the query parameters are ignored, but a documented one with a value its schema forbids
    is still refused (422), so that the server and the OpenAPI contract agree."""
    if q.get("k") is not None:
        parse_k(q.get("k"), cap)
    if q.get("decode") is not None:
        parse_decode(q.get("decode"))
    if q.get("lang_fusion") is not None:
        parse_lang_fusion(q.get("lang_fusion"))
    if q.get("motion_intent") is not None:
        parse_motion_intent(q.get("motion_intent"))
    if scene and q.get("refine") is not None:
        parse_refine(q.get("refine"))
    if scene and q.get("frame_convention") not in (None, "z_up", "optical"):
        raise RequestError(422, f"frame_convention: {q.get('frame_convention')!r} is unknown; use z_up or optical")


def parse_refine(value: Any) -> str | None:
    """The scene route's ``refine`` (None: not asked, the server's default applies)."""
    if value is None:
        return None
    if value not in ("none", "icp"):
        raise RequestError(422, f"refine: {value!r} is unknown; use none or icp (ICP of the library part)")
    return str(value)


def _parse_weight(value: Any, name: str, maximum: float, meaning: str) -> float | None:
    """A request's weight ``name``: a number in 0..maximum, or its text in a query string; None: not asked; else 422
    saying the range and ``meaning``."""
    if value is None:
        return None
    try:
        w = (
            float(value)
            if isinstance(value, str) or (isinstance(value, int | float) and not isinstance(value, bool))
            else None
        )
    except ValueError:
        w = None
    if w is None or not 0.0 <= w <= maximum:
        raise RequestError(422, f"{name}: {value!r} is not a number in 0..{maximum:g} ({meaning})")
    return w


def parse_lang_fusion(value: Any) -> float | None:
    """``lang_fusion``: a weight in 0..MAX_LANG_FUSION (a number, or its text in a query string); None: not asked."""
    meaning = "0: the embedding's similarity alone; 1: it and the language similarity weighed alike, each standardised"
    return _parse_weight(value, "lang_fusion", MAX_LANG_FUSION, meaning)


def parse_motion_intent(value: Any) -> float | None:
    """``motion_intent``: a weight in 0..MAX_MOTION_INTENT (a number, or its text in a query string); None: not
    asked."""
    meaning = "0: off; w adds w · log P(the trajectory's motion kind | the instruction) to its score"
    return _parse_weight(value, "motion_intent", MAX_MOTION_INTENT, meaning)


def parse_decode(value: Any) -> str | None:
    """``decode`` (None: not asked, the server's default ``DME_DECODE`` applies)."""
    if value is None:
        return None
    if value not in ("argmax", "mbr"):
        raise RequestError(422, f"decode: {value!r} is unknown; use argmax or mbr (consensus)")
    return str(value)


MAX_FRAME_ID_CHARS = 256


def parse_frame_id(value: Any) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value or len(value) > MAX_FRAME_ID_CHARS or not value.isprintable():
        raise RequestError(
            422, f"frame_id: expected a printable string of 1..{MAX_FRAME_ID_CHARS} characters, e.g. 'camera_link'"
        )
    return value


MAX_INSTRUCTION_CHARS = 1000


def check_instructions(items: Sequence[Any]) -> list[str]:
    from dme.language import tokenize

    out = []
    for i, text in enumerate(items):
        where = "instruction" if len(items) == 1 else f"steps[{i}]"
        if not isinstance(text, str):
            raise RequestError(422, f"{where}: expected a string, got {type(text).__name__}")
        if not text.strip():
            raise RequestError(422, f"{where}: the instruction is empty; say what to do, e.g. 'Pull the handle'")
        if len(text) > MAX_INSTRUCTION_CHARS:
            raise RequestError(
                422, f"{where}: {len(text):,} characters is more than {MAX_INSTRUCTION_CHARS:,}; send a short sentence"
            )
        if "\ufffd" in text:  # what a query string's invalid UTF-8 decodes to
            raise RequestError(422, f"{where}: the instruction is not valid UTF-8 text; percent-encode UTF-8")
        if not tokenize(text):
            raise RequestError(422, f"{where}: the instruction has no words; say what to do, e.g. 'Pull the handle'")
        out.append(text)
    return out


def parse_k(value: Any, cap: int) -> int:
    if value is None:
        return 1
    try:
        k = int(value)
    except (TypeError, ValueError):
        raise RequestError(422, f"k: {value!r} is not an integer") from None
    if isinstance(value, float) and value != k:
        raise RequestError(422, f"k: {value!r} is not an integer")
    if not 1 <= k <= cap:
        raise RequestError(422, f"k: {k} is outside 1..{cap} (the server's top-k cap, DME_TOP_K_CAP)")
    return k


async def parse_cloud_request(
    request: Request, limit: int, max_points: int, cap: int, scene: bool, body_timeout_s: float | None = None
) -> CloudRequest:
    """Parse a JSON or binary inference request (see the module docstring)."""
    mt = media_type(request)
    q = request.query_params
    fmt_param = q.get("format")
    if mt in JSON_TYPES and fmt_param is None:
        body = await read_body(request, limit, body_timeout_s)
        try:
            doc = json.loads(body)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            msg = f"body is not valid JSON ({exc}); send an object with 'points' and 'instruction'"
            raise RequestError(400, msg) from None
        if not isinstance(doc, dict):
            raise RequestError(422, "body must be a JSON object with 'points' and 'instruction'")
        if "points" not in doc:
            raise RequestError(422, "body: missing field 'points' (a list of [x, y, z] in metres)")
        raw_points, rows = finite_rows(doc["points"], "points") if scene else (doc["points"], None)
        points = parse_points(raw_points, max_points, "points")
        raw_instr = doc.get("steps") if scene and doc.get("steps") is not None else doc.get("instruction")
        k_value, frame_value, origin_value, payload = doc.get("k"), doc.get("frame"), doc.get("sensor_origin"), "json"
        get: Any = doc.get
        check_ignored_query(q, cap, scene)
    else:
        if fmt_param is not None:
            fmt = fmt_param.lower()
            from dme.geometry.pointcloud_io import FORMATS

            if fmt not in FORMATS:
                raise RequestError(415, f"format={fmt_param!r} is unknown; use one of {', '.join(FORMATS)}")
        elif mt in CONTENT_TYPES:
            fmt = CONTENT_TYPES[mt]
        else:
            known = ", ".join(["application/json", *CONTENT_TYPES])
            raise RequestError(
                415, f"Content-Type {mt or '(none)'!r} is not supported; use one of {known} (or ?format=ply|pcd|...)"
            )
        body = await read_body(request, limit, body_timeout_s)
        if not body:
            raise RequestError(400, "the body is empty; send the point cloud as the request body")
        points, rows = parse_binary_cloud_rows(body, fmt, max_points, drop_nonfinite=scene)
        steps = q.getlist("step")
        raw_instr = steps if scene and steps else q.get("instruction")
        k_value, frame_value, origin_value, payload = q.get("k"), q.get("frame"), q.get("sensor_origin"), fmt
        get = q.get
    convention, T_ws, up = (get("frame_convention"), get("T_world_sensor"), get("up")) if scene else (None,) * 3
    if convention is not None and not isinstance(convention, str):
        raise RequestError(422, "frame_convention: expected a string (z_up or optical)")
    if raw_instr is None:
        need = "'instruction' (or 'steps' for a manual)" if scene else "'instruction'"
        raise RequestError(422, f"missing {need}; say what to do, e.g. instruction='Pull the handle'")
    items = raw_instr if isinstance(raw_instr, list) else [raw_instr]
    if not items:
        raise RequestError(422, "steps: a manual needs at least one step")
    instructions = check_instructions(items)
    return CloudRequest(
        points=points,
        instructions=instructions,
        k=parse_k(k_value, cap),
        frame=None if frame_value is None else parse_frame(frame_value),
        sensor_origin=None if origin_value is None else _numbers(origin_value, 3, "sensor_origin"),
        payload=payload,
        rows=rows,
        frame_id=parse_frame_id(get("frame_id")),
        decode=parse_decode(get("decode")),
        lang_fusion=parse_lang_fusion(get("lang_fusion")),
        motion_intent=parse_motion_intent(get("motion_intent")),
        refine=parse_refine(get("refine")) if scene else None,
        frame_convention=convention,
        T_world_sensor=None if T_ws is None else parse_frame(T_ws, "T_world_sensor"),
        up=None if up is None else _numbers(up, 3, "up"),
    )
