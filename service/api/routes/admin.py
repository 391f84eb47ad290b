"""Admin: reload a new artifact without downtime (disabled unless DME_ADMIN_API_KEY is set)."""

from __future__ import annotations

import json

from fastapi import APIRouter, HTTPException, Request

from index_builder.artifact import ArtifactError
from service.api.deps import AdminAuth, RuntimeDep
from service.schemas import ErrorOut, ReloadOut

router = APIRouter(prefix="/v1/admin", tags=["admin"], dependencies=[AdminAuth])


@router.post(
    "/reload",
    operation_id="admin_reload",
    response_model=ReloadOut,
    responses={code: {"model": ErrorOut} for code in (400, 401, 403, 422)},
    openapi_extra={
        "requestBody": {
            "required": False,
            "content": {
                "application/json": {"schema": {"type": "object", "properties": {"artifact": {"type": "string"}}}}
            },
        }
    },
)
async def reload(request: Request, runtime: RuntimeDep) -> dict[str, object]:
    body = await request.body()
    path = runtime.settings.artifact
    if body.strip():
        try:
            doc = json.loads(body)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise HTTPException(
                400, f'body is not valid JSON ({exc}); send {{"artifact": "/path"}} or nothing'
            ) from None
        if not isinstance(doc, dict) or not isinstance(doc.get("artifact", path), str):
            raise HTTPException(422, "body: 'artifact' must be a path string")
        path = doc.get("artifact", path)
        try:
            ok = "\x00" not in path and bool(path.encode())
        except UnicodeEncodeError:  # lone surrogates from a JSON \ud800 escape
            ok = False
        if not ok:
            raise HTTPException(422, "body: 'artifact' must be a non-empty path without NUL or lone surrogates")
    old = runtime.holder.current
    try:
        new, _ = await runtime.holder.reload(path, runtime.loader_executor)
    except ArtifactError as exc:
        runtime.metrics.reloads.labels("refused").inc()
        keep = f"; still serving {old.version}" if old is not None else ""
        raise HTTPException(422, f"artifact refused: {exc}{keep}") from None
    runtime.metrics.reloads.labels("ok").inc()
    return {
        "artifact_version": new.version,
        "previous_version": None if old is None else old.version,
        "path": str(new.path),
        "trajectories": len(new.library),
    }
