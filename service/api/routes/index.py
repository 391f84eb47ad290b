"""The served artifact's manifest summary."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from service.api.deps import ArtifactDep, InferenceAuth
from service.schemas import ErrorOut, IndexOut

router = APIRouter(prefix="/v1", tags=["index"], dependencies=[InferenceAuth])


@router.get(
    "/index",
    operation_id="get_index",
    response_model=IndexOut,
    responses={code: {"model": ErrorOut} for code in (401, 503)},
)
async def get_index(art: ArtifactDep) -> dict[str, Any]:
    m = art.manifest
    return {
        "artifact_version": art.version,
        "format_version": m["format_version"],
        "created_utc": m.get("created_utc"),
        "path": str(art.path),
        "counts": m.get("counts", {}),
        "index": m.get("index", {}),
        "dataset": m.get("dataset", {}),
        "packages": m.get("packages", {}),
        "segments": art.segments is not None,
        "embed_precision": art.extras.get("embed_precision", "fp32"),
    }
