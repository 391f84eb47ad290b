"""What an executor needs of a scene answer, per retrieved trajectory (issue 16): the frame its scene waypoints
were mapped with, how well the library part fits the observed segment there, and the approach direction.

    regs = registrations(artifact, hits, cand, points, "icp")       # on a worker thread (ICP, ~1-15 ms per hit)
    annotate(artifact, hits, regs, sensor, hit_cache(artifact, speed))   # on the event loop (the hit cache)

``refine``: ``icp`` refines the candidate's frame per hit by ICP of that hit's library part to the observed
segment (:func:`index_builder.scene_path.refine_frame`) and maps the hit's ``waypoints_scene`` with the result;
``none`` keeps the candidate's frame and reports its fit score. Each hit gains ``transform`` (4×4 row-major, part
→ the request's frame: the one its ``waypoints_scene`` used), ``fit`` (method, fitness, rmse, refined, the start's
fitness and rmse, reason; null numbers when the artifact has no part points) and ``approach`` (unit vector in
the request's frame: the tool's x axis, wrist → fingertips, at the first waypoint where the gripper closes, or the
first waypoint when it never does).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dme.data.types import Gripper, Trajectory
from index_builder.artifact import Artifact
from index_builder.scene_path import refine_frame
from service.frames import SensorFrame


def registrations(artifact: Artifact, hits: list[dict[str, Any]], cand: Any, points: np.ndarray, refine: str) -> list:
    """One :class:`dme.geometry.registration.Registration` per hit (``points``: the pipeline's frame)."""
    lib = artifact.library
    return [refine_frame(artifact, lib.row_of[int(h["id"])], cand, points, refine) for h in hits]


def approach_direction(traj: Trajectory) -> np.ndarray:
    """The tool's x axis at the first closing waypoint (the first waypoint when the gripper never closes)."""
    closing = np.nonzero(traj.gripper != Gripper.OPEN)[0]
    i = int(closing[0]) if closing.size else 0
    x = Rotation.from_quat(traj.orientations[i]).as_matrix()[:, 0]
    return x / np.linalg.norm(x)


def _number(v: float, digits: int) -> float | None:
    return None if not math.isfinite(v) else round(float(v), digits)


def fit_record(reg: Any) -> dict[str, Any]:
    return {
        "method": reg.method,
        "fitness": _number(reg.fitness, 4),
        "rmse": _number(reg.rmse, 6),
        "refined": bool(reg.refined),
        "initial_fitness": _number(reg.initial_fitness, 4),
        "initial_rmse": _number(reg.initial_rmse, 6),
        "reason": reg.reason or None,
    }


def annotate(artifact: Artifact, hits: list[dict[str, Any]], regs: list, sensor: SensorFrame, cache: Any) -> None:
    """Add ``transform``, ``fit`` and ``approach`` to each hit; refined hits get their scene waypoints anew from
    ``cache`` (:class:`service.pipeline.HitCache`)."""
    lib = artifact.library
    for hit, reg in zip(hits, regs, strict=True):
        row = lib.row_of[int(hit["id"])]
        frame_out = sensor.frame_out(reg.transform)
        if reg.refined:
            hit["waypoints_scene"] = cache.scene_waypoints(row, frame_out)
        hit["transform"] = frame_out.tolist()
        hit["fit"] = fit_record(reg)
        a = frame_out[:3, :3] @ approach_direction(lib.normalized_trajectory(row))
        hit["approach"] = (a / np.linalg.norm(a)).round(6).tolist()
