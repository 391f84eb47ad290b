"""Library trajectories by id."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

from service.api.deps import ArtifactDep, InferenceAuth
from service.schemas import ErrorOut, LibraryTrajectoryOut

router = APIRouter(prefix="/v1", tags=["trajectories"], dependencies=[InferenceAuth])


@router.get(
    "/trajectories/{trajectory_id}",
    operation_id="get_trajectory",
    response_model=LibraryTrajectoryOut,
    responses={code: {"model": ErrorOut} for code in (401, 404, 422, 503)},
)
async def get_trajectory(trajectory_id: int, art: ArtifactDep) -> dict[str, Any]:
    lib = art.library
    row = lib.row_of.get(trajectory_id)
    if row is None:
        raise HTTPException(
            404,
            f"no trajectory with id {trajectory_id} in artifact {art.version} (ids are those returned by /v1/infer)",
        )
    e = lib.entries[row]
    return {
        "id": e.id,
        "demo_id": e.demo_id,
        "pair_id": e.pair_id,
        "source": {"object_id": e.object_id, "part_name": e.part_name, "instruction": e.instruction},
        "waypoints": lib.normalized_trajectory(row).to_dicts(),
        "raw_waypoints": lib.raw_trajectory(row).to_dicts(),
        "artifact_version": art.version,
    }
