"""Admin: reload a new artifact without downtime (disabled unless DME_ADMIN_API_KEY is set). With several workers
the reload reaches every one of them before it answers (service.reload_sync)."""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, HTTPException, Request

from index_builder.artifact import ArtifactError
from service.api.deps import AdminAuth, RuntimeDep
from service.runtime import Runtime
from service.schemas import ErrorOut, ReloadOut

router = APIRouter(prefix="/v1/admin", tags=["admin"], dependencies=[AdminAuth])


@router.post(
    "/reload",
    operation_id="admin_reload",
    response_model=ReloadOut,
    response_model_exclude_unset=True,  # "workers" only with several workers
    responses={code: {"model": ErrorOut} for code in (400, 401, 403, 409, 422, 503)},
    openapi_extra={
        "requestBody": {
            "required": False,
            "content": {
                "application/json": {"schema": {"type": "object", "properties": {"artifact": {"type": "string"}}}}
            },
        }
    },
)
async def reload(request: Request, runtime: RuntimeDep) -> dict[str, Any]:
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
    sync = runtime.reload_sync
    if sync is None:  # one worker: its own reload
        return await _reload_here(runtime, path)
    # several workers: one reload at a time; load here, publish, wait until every worker serves it
    timeout = runtime.settings.reload_timeout_s
    try:
        async with sync.lock(timeout):
            answer = await _reload_here(runtime, path)
            seq = sync.publish(answer["path"], answer["artifact_version"])
            sync.acknowledge(seq, answer["artifact_version"])
            acks = await sync.wait_for(seq, runtime.settings.workers, timeout)
    except TimeoutError:
        raise HTTPException(409, f"another reload has been in progress for {timeout:g} s; retry later") from None
    served = {str(pid): a.get("version") for pid, a in sorted(acks.items()) if a.get("seq", 0) >= seq}
    behind = [
        f"worker {pid}: {a.get('error') or 'serves ' + str(a.get('version'))}"
        for pid, a in sorted(acks.items())
        if a.get("seq", 0) >= seq and a.get("version") != answer["artifact_version"]
    ]
    missing = runtime.settings.workers - len(served)
    if behind or missing > 0:
        why = "; ".join(behind + ([f"{missing} worker(s) did not answer within {timeout:g} s"] if missing > 0 else []))
        raise HTTPException(503, f"artifact {answer['artifact_version']} published, not served by every worker: {why}")
    return {**answer, "workers": served}


async def _reload_here(runtime: Runtime, path: str) -> dict[str, Any]:
    """Load, warm and swap ``path`` in this worker (a refused artifact → 422, the old one keeps serving)."""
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
