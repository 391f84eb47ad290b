"""Example request bodies, named by the operation they are for (``GET /v1/examples/{name}``), and the OpenAPI
examples of every route (:func:`add_openapi_examples`): small bodies inline, the scene cloud (20,000 points:
too large to inline) by ``externalValue`` pointing at ``/v1/examples/infer_scene``.

    curl -s localhost:8000/v1/examples/infer_scene | curl -s -H 'Content-Type: application/json' -d @- \\
        localhost:8000/v1/infer
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from fastapi import APIRouter, HTTPException
from fastapi.responses import Response

from service.pipeline import dumps
from service.schemas import ErrorOut

router = APIRouter(prefix="/v1", tags=["examples"])


def part_example() -> dict[str, Any]:
    """A handle-like bar of 96 points (part frame, metres) and an instruction."""
    rng = np.random.default_rng(0)
    bar = np.column_stack([rng.uniform(-0.06, 0.06, 96), rng.normal(0, 0.004, 96), rng.normal(0.02, 0.004, 96)])
    return {"points": np.round(bar, 4).tolist(), "instruction": "Pull the handle", "k": 2}


@functools.cache
def scene_example() -> bytes:
    """A synthetic single view (:func:`dme.segmentation.toy.toy_scene`, box with lever and handle), mm-rounded."""
    from dme.segmentation.toy import toy_scene

    scene = toy_scene("box_lever_handle", n_points=20_000, seed=0)
    doc = {
        "points": np.round(scene.points.astype(np.float64), 3).tolist(),
        "instruction": "Pull the handle",
        "sensor_origin": np.round(scene.sensor_origin.astype(np.float64), 3).tolist(),
        "k": 1,
    }
    return dumps(doc)


BODIES = {"infer_part": lambda: dumps(part_example()), "infer_scene": scene_example, "admin_reload": lambda: b"{}"}


@router.get(
    "/examples/{name}",
    operation_id="get_example",
    response_class=Response,
    responses={200: {"content": {"application/json": {}}}, 404: {"model": ErrorOut}},
)
async def get_example(name: str) -> Response:
    """The example JSON request body of the operation ``name`` (``infer_part``, ``infer_scene``, ``admin_reload``)."""
    make = BODIES.get(name)
    if make is None:
        raise HTTPException(404, f"no example named {name!r}; examples: {', '.join(BODIES)}")
    return Response(make(), media_type="application/json")


# per operation id: parameter examples and/or a JSON request body example (inline ``value`` or ``externalValue``)
PARAMETER_EXAMPLES: dict[str, dict[str, Any]] = {
    "get_trajectory": {"trajectory_id": 0},
    "get_example": {"name": "infer_scene"},
}


def body_examples() -> dict[str, dict[str, Any]]:
    return {
        "infer_part": {"part": {"summary": "a handle-like part in its own frame", "value": part_example()}},
        "infer_scene": {
            "scene": {
                "summary": "a synthetic single view of a box with a lever and a handle (20,000 points)",
                "externalValue": "/v1/examples/infer_scene",
            }
        },
        "admin_reload": {"default": {"summary": "reload the configured DME_ARTIFACT", "value": {}}},
    }


RESPONSE_EXAMPLES: dict[str, Any] = {
    "healthz": {"status": "ok"},
    "readyz": {"ready": True, "artifact_version": "20261217-ee78a5d8b498", "detail": None},
}


def add_openapi_examples(schema: dict[str, Any]) -> dict[str, Any]:
    """Put the examples into a generated OpenAPI document (in place): every path parameter and every JSON
    request body gets one; the routes without input need none."""
    bodies = body_examples()
    for item in schema.get("paths", {}).values():
        for op in item.values():
            oid = op.get("operationId")
            for p in op.get("parameters", []):
                if p["name"] in PARAMETER_EXAMPLES.get(oid, {}):
                    p["example"] = PARAMETER_EXAMPLES[oid][p["name"]]
            if oid in bodies:
                op["requestBody"]["content"]["application/json"]["examples"] = bodies[oid]
            if oid in RESPONSE_EXAMPLES:
                op["responses"]["200"]["content"]["application/json"]["example"] = RESPONSE_EXAMPLES[oid]
    return schema
