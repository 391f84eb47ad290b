"""Inference: a pre-segmented part (``/v1/infer/part``) or a whole scene (``/v1/infer``).

Bodies: JSON or binary point clouds (see :mod:`service.payloads` for content types and query parameters).

The hot routes take only the request and check the API key (401) and the artifact (503), in that order, inline:
FastAPI's per-request dependency solving cost more CPU than the checks themselves.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response

from dme.evaluation.fusion import MAX_LANG_FUSION
from index_builder.artifact import Artifact
from index_builder.motion_intent import MAX_MOTION_INTENT
from service.api.deps import check_inference_key, current_artifact
from service.errors import OverloadedError
from service.frames import CONVENTIONS
from service.payloads import CONTENT_TYPES, RequestError, parse_cloud_request
from service.pipeline import Timer, dumps
from service.runtime import Runtime
from service.schemas import ErrorOut, PartInferenceOut, SceneInferenceOut

router = APIRouter(prefix="/v1", tags=["inference"])

_POINTS = {"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}}
_MATRIX = {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}
_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}


MAX_ALTERNATIVES = 10
_ALTERNATIVES = {
    "type": "integer", "minimum": 0, "maximum": MAX_ALTERNATIVES, "default": 0,
    "description": "scene route, any body: list that many runner-up segments per step (`candidates`: boxes, scores)",
}  # fmt: skip

_REFINE = {
    "type": "string", "enum": ["none", "icp"],
    "description": "pose refinement per trajectory: icp registers its library part to the segment (default: the "
    "server's DME_REFINE); each trajectory reports transform, fit and approach either way",
}  # fmt: skip

_LANG_FUSION = {
    "type": "number", "minimum": 0, "maximum": MAX_LANG_FUSION,
    "description": "language fusion: each trajectory's score becomes z(similarity) + w · z(language similarity of "
    "the instruction to the trajectory's library instruction); 0 = the embedding alone (default: the server's "
    "DME_LANG_FUSION)",
}  # fmt: skip

_MOTION_INTENT = {
    "type": "number", "minimum": 0, "maximum": MAX_MOTION_INTENT,
    "description": "motion intent: adds w · log P(the trajectory's motion kind | the instruction), learned from the "
    "library's own demonstrations, to each trajectory's score; 0 = off (default: the server's DME_MOTION_INTENT)",
}  # fmt: skip

_BINARY_INSTRUCTION = (
    "with a binary body: required (on the scene route, or repeated `step`); ignored with a JSON body, "
    "which carries its own"
)


def _body(scene: bool) -> dict[str, Any]:
    props: dict[str, Any] = {
        "points": {**_POINTS, "minItems": 1, "description": "N×3 points in metres"},
        "instruction": {"type": "string", "minLength": 1},
        "k": {"type": "integer", "minimum": 1, "default": 1},
    }
    props["decode"] = {
        "type": "string", "enum": ["argmax", "mbr"],
        "description": "argmax: highest similarity first; mbr: least expected DTW-MT first (consensus); "
        "when absent, the server's DME_DECODE (argmax unless set)",
    }  # fmt: skip
    props["lang_fusion"] = _LANG_FUSION
    props["motion_intent"] = _MOTION_INTENT
    props["frame_id"] = {"type": "string", "maxLength": 256, "description": "echoed in the answer (e.g. a tf frame)"}
    if scene:
        props["points"]["description"] = "N×3 points in metres, in the sensor frame; NaN/inf rows (holes) are dropped"
        props["steps"] = {"type": "array", "items": {"type": "string", "minLength": 1}, "minItems": 1}
        props["sensor_origin"] = {
            **_VEC3,
            "description": "camera position in the points' frame (default: the origin, or T_world_sensor's)",
        }
        props["frame_convention"] = {
            "type": "string",
            "enum": list(CONVENTIONS),
            "default": "z_up",
            "description": "z_up: z is up; optical: x right, y down, z forward (a camera optical frame)",
        }
        props["T_world_sensor"] = {**_MATRIX, "description": "sensor pose in a z-up world (4×4); not with up"}
        props["up"] = {**_VEC3, "description": "the up direction in the sensor frame; not with T_world_sensor"}
        props["refine"] = _REFINE
    else:
        props["frame"] = {**_MATRIX, "description": "T_scene_part (4×4); default identity"}
    body: dict[str, Any] = {"type": "object", "properties": props, "required": ["points"]}
    if scene:  # an instruction or a manual
        body["anyOf"] = [{"required": ["instruction"]}, {"required": ["steps"]}]
    else:
        body["required"].append("instruction")
    content: dict[str, Any] = {"application/json": {"schema": body}}
    for ct in CONTENT_TYPES:
        content[ct] = {"schema": {"type": "string", "format": "binary"}}
    # binary bodies carry everything else in the query string (ignored for JSON bodies)
    q: list[tuple[str, dict[str, Any]]] = [
        ("instruction", {"type": "string", "description": _BINARY_INSTRUCTION}),
        ("k", {"type": "integer", "minimum": 1}),
        ("format", {"type": "string", "enum": sorted(set(CONTENT_TYPES.values()))}),
    ]
    q.append(("frame_id", {"type": "string"}))
    q.append(("decode", {"type": "string", "enum": ["argmax", "mbr"]}))
    q.append(("lang_fusion", _LANG_FUSION))
    q.append(("motion_intent", _MOTION_INTENT))
    if scene:
        q += [("step", {"type": "array", "items": {"type": "string"}}), ("sensor_origin", {"type": "string"})]
        q.append(("alternatives", _ALTERNATIVES))
        q.append(("refine", _REFINE))
        q += [
            ("frame_convention", {"type": "string", "enum": list(CONVENTIONS)}),
            ("T_world_sensor", {"type": "string", "description": "16 comma-separated numbers, row-major"}),
            ("up", {"type": "string", "description": "3 comma-separated numbers"}),
        ]
    else:
        q.append(("frame", {"type": "string", "description": "16 comma-separated numbers, row-major"}))
    params = [{"name": n, "in": "query", "required": False, "schema": sch} for n, sch in q]
    return {"parameters": params, "requestBody": {"required": True, "content": content}}


def _alternatives(request: Request) -> int:
    """The ``alternatives`` query parameter (0..MAX_ALTERNATIVES; any body type), 422 otherwise."""
    raw = request.query_params.get("alternatives")
    if raw is None:
        return 0
    try:
        n = int(raw)
    except ValueError:
        n = -1
    if not 0 <= n <= MAX_ALTERNATIVES:
        raise RequestError(422, f"alternatives: {raw!r} is not an integer in 0..{MAX_ALTERNATIVES}")
    return n


def _begin(request: Request, scene: bool) -> tuple[Runtime, Artifact]:
    """API key (401), artifact (503), then admission (429 with ``Retry-After`` when this worker's queue is full:
    refusing at once, before the body is read, keeps the latency of the admitted requests bounded)."""
    runtime: Runtime = request.app.state.runtime
    check_inference_key(request, runtime.settings)
    art = current_artifact(runtime)
    reason = runtime.queue_full(scene, request.scope.get("client"))
    if reason is not None:
        runtime.metrics.shed.labels("scene" if scene else "part").inc()
        raise OverloadedError(reason, runtime.settings.retry_after_s)
    return runtime, art


_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorOut} for code in (400, 401, 408, 413, 415, 422, 429, 503)
}


Answer = Callable[[Runtime, Artifact, Timer], Awaitable[dict[str, Any]]]


async def _serve(request: Request, scene: bool, answer: Answer) -> Response:
    """What both inference routes do around their pipeline: admission (:func:`_begin`), the in-flight counts while
    ``answer(runtime, artifact, timer)`` parses the body and runs the pipeline, the admission model's and the
    stages' metrics, the JSON response."""
    runtime, art = _begin(request, scene=scene)
    timer = Timer()
    ahead = runtime.admitted_behind(scene=scene)
    runtime.in_flight += 1
    if scene:
        runtime.scene_in_flight += 1
    try:
        doc = await answer(runtime, art, timer)
    finally:
        runtime.in_flight -= 1
        if scene:
            runtime.scene_in_flight -= 1
    runtime.observe_service(scene, ahead, timer.t0, timer.ms.get("parse", 0.0))
    runtime.metrics.observe_stages(doc["timings_ms"])
    return Response(dumps(doc), media_type="application/json")


@router.post(
    "/infer/part",
    operation_id="infer_part",
    response_model=PartInferenceOut,
    responses=_ERRORS,
    openapi_extra=_body(scene=False),
)
async def infer_part_route(request: Request) -> Response:
    async def answer(runtime: Runtime, art: Artifact, timer: Timer) -> dict[str, Any]:
        s = runtime.settings
        req = await parse_cloud_request(request, s.max_body_bytes, s.max_points, s.top_k_cap, False, s.body_timeout_s)
        timer.lap("parse")
        return await runtime.pipeline(art).part(req, timer)

    return await _serve(request, False, answer)


@router.post(
    "/infer",
    operation_id="infer_scene",
    response_model=SceneInferenceOut,
    responses=_ERRORS,
    openapi_extra=_body(scene=True),
)
async def infer_scene_route(request: Request) -> Response:
    async def answer(runtime: Runtime, art: Artifact, timer: Timer) -> dict[str, Any]:
        s = runtime.settings
        alternatives = _alternatives(request)
        req = await parse_cloud_request(request, s.max_body_bytes, s.max_points, s.top_k_cap, True, s.body_timeout_s)
        timer.lap("parse")
        return await runtime.pipeline(art).scene(req, timer, alternatives)

    return await _serve(request, True, answer)
