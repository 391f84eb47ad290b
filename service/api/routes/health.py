"""Liveness (process up) and readiness (model + index loaded and warmed)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from service.api.deps import RuntimeDep
from service.schemas import HealthOut, ReadyOut

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="healthz", response_model=HealthOut)
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


@router.get("/readyz", operation_id="readyz", response_model=ReadyOut, responses={503: {"model": ReadyOut}})
async def readyz(runtime: RuntimeDep) -> JSONResponse:
    art = runtime.holder.current
    if art is None:
        detail = runtime.holder.last_error or "loading"
        return JSONResponse({"ready": False, "artifact_version": None, "detail": detail}, status_code=503)
    return JSONResponse({"ready": True, "artifact_version": art.version, "detail": None})
