"""What an executor needs of a scene answer, per retrieved trajectory (issue 16): the frame its scene waypoints
were mapped with, how well the library part fits the observed segment there, the approach direction, and the
trajectory fitted to the observed part.

    frames = registrations(artifact, hits, cand, points, "icp", fit_grasp=True)   # a worker thread (ICP: 1-15 ms)
    annotate(artifact, hits, frames, sensor, hit_cache(artifact, speed), fit_grasp=True)   # on the event loop

``refine``: ``icp`` refines the candidate's frame per hit by ICP of that hit's library part to the observed
segment (:func:`index_builder.scene_path.refine_frame`) and maps the hit's ``waypoints_scene`` with the result;
``none`` keeps the candidate's frame and reports its fit score. Each hit gains ``transform`` (4×4 row-major, part
→ the request's frame: the one its ``waypoints_scene`` used), ``fit`` (method, fitness, rmse, refined, the start's
fitness and rmse, reason; null numbers when the artifact has no part points) and ``approach`` (unit vector in
the request's frame: the tool's x axis, wrist → fingertips, at the first waypoint where the gripper closes, or the
first waypoint when it never does).

``fit_grasp`` (server setting ``DME_FIT_GRASP``): each hit's trajectory is fitted to the observed segment in its
frame (:func:`index_builder.scene_path.fitted_trajectory`, :mod:`dme.geometry.grasp_fit`: a turn about the part's
axis, its grasp lowered onto the part); a hit it changed gets ``waypoints_part`` and ``waypoints_scene`` of the
fitted trajectory (the transform still maps the one onto the other), and every hit ``grasp_fit`` (what changed;
null when the setting is off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dme.data.types import Gripper, Trajectory
from dme.geometry.grasp_fit import GraspFitConfig, GraspFitInfo
from dme.trajectory import transform
from index_builder.artifact import Artifact
from index_builder.scene_path import fitted_trajectory, refine_frame
from service.frames import SensorFrame


@dataclass(frozen=True)
class HitFrame:
    """Per hit: the frame it is mapped with and the part-frame trajectory to map (fitted when asked)."""

    registration: Any  # dme.geometry.registration.Registration
    trajectory: Trajectory
    grasp_fit: GraspFitInfo


def registrations(
    artifact: Artifact, hits: list[dict[str, Any]], cand: Any, points: np.ndarray, refine: str, fit_grasp: bool = False
) -> list[HitFrame]:
    """One :class:`HitFrame` per hit (``points``: the pipeline's frame)."""
    lib = artifact.library
    fit = GraspFitConfig() if fit_grasp else None
    out = []
    for h in hits:
        row = lib.row_of[int(h["id"])]
        reg = refine_frame(artifact, row, cand, points, refine)
        traj, info = fitted_trajectory(artifact, row, cand, points, reg.transform, fit)
        out.append(HitFrame(reg, traj, info))
    return out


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


def annotate(
    artifact: Artifact,
    hits: list[dict[str, Any]],
    frames: list[HitFrame],
    sensor: SensorFrame,
    cache: Any,
    fit_grasp: bool = False,
) -> None:
    """Add ``transform``, ``fit``, ``approach`` and ``grasp_fit`` to each hit; refined hits get their scene
    waypoints anew from ``cache`` (:class:`service.pipeline.HitCache`), fitted ones both waypoint lists."""
    lib = artifact.library
    for hit, hf in zip(hits, frames, strict=True):
        row, reg = lib.row_of[int(hit["id"])], hf.registration
        frame_out = sensor.frame_out(reg.transform)
        if hf.grasp_fit.changed:
            hit["waypoints_part"] = cache.trajectory_waypoints(hf.trajectory)
            hit["waypoints_scene"] = cache.trajectory_waypoints(transform(hf.trajectory, frame_out))
        elif reg.refined:
            hit["waypoints_scene"] = cache.scene_waypoints(row, frame_out)
        hit["transform"] = frame_out.tolist()
        hit["fit"] = fit_record(reg)
        hit["grasp_fit"] = hf.grasp_fit.to_json() if fit_grasp else None
        a = frame_out[:3, :3] @ approach_direction(hf.trajectory)
        hit["approach"] = (a / np.linalg.norm(a)).round(6).tolist()
