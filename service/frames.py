"""Sensor frames and conventions of the scene route, and the waypoint timing of every answer.

The pipeline (segmentation, part frames, ranking) works in a z-up frame. A scene request may send its cloud as
the camera gives it and say how to get there:

* ``frame_convention``: ``z_up`` (default: the cloud is already in a frame with z up, as before) or ``optical``
  (a camera optical frame: x right, y down, z forward — ROS ``*_optical_frame``, OpenCV, RealSense).
* ``T_world_sensor`` (4×4, row-major): the sensor's pose in a z-up world frame (e.g. from tf); the cloud is mapped
  by it. Its translation is the sensor origin unless ``sensor_origin`` is given.
* ``up`` (3 numbers, in the sensor frame): the direction opposite to gravity as the sensor sees it (e.g. from its
  IMU); the cloud is rotated so that ``up`` becomes +z, the viewing direction (optical +z, or +y for ``z_up``)
  staying as close to +y as possible. Without ``T_world_sensor`` or ``up``, an ``optical`` camera is taken as
  level: up = −y.

``T_world_sensor`` and ``up`` together are refused (two answers to one question). ``sensor_origin`` is always
in the request's frame. The answer comes back in the frame the request's points are in: segment frames,
transforms, bounding boxes (axis-aligned in that frame) and ``waypoints_scene`` are mapped back; the response
says so in ``frame`` (``{"id": frame_id, "convention": ..., "T_internal_request": 4×4}``, the z-up frame the
pipeline used, for debugging).

Waypoint timing (:func:`time_from_start`): a constant-speed model — between two waypoints the time is the larger
of (distance / ``DME_WAYPOINT_SPEED_M_S``) and (rotation angle / ``DME_WAYPOINT_ANGULAR_SPEED_RAD_S``), plus
``DME_GRIPPER_CHANGE_S`` when the gripper state changes; the first waypoint is at 0 s. Rigid transforms keep
distances and angles, so part- and scene-frame waypoints have the same times (a ROS ``JointTrajectory`` /
``PoseArray`` with one stamp per pose).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from dme.data.types import Trajectory
from index_builder.errors import BadInputError

Convention = Literal["z_up", "optical"]
CONVENTIONS: tuple[str, ...] = ("z_up", "optical")
# optical (x right, y down, z forward) → z-up (x right, y forward, z up)
R_ZUP_OPTICAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_FORWARD = {"z_up": np.array([0.0, 1.0, 0.0]), "optical": np.array([0.0, 0.0, 1.0])}
_IMAGE_UP = {"z_up": np.array([0.0, 0.0, 1.0]), "optical": np.array([0.0, -1.0, 0.0])}


@dataclass(frozen=True)
class SensorFrame:
    """How the request's frame maps into the pipeline's z-up frame: ``p_internal = T @ p_request``."""

    convention: str = "z_up"
    T_internal_request: np.ndarray | None = None  # None: identity (nothing to do)
    frame_id: str | None = None

    @property
    def identity(self) -> bool:
        return self.T_internal_request is None

    def matrix(self) -> np.ndarray:
        return np.eye(4) if self.T_internal_request is None else self.T_internal_request

    def points_in(self, points: np.ndarray) -> np.ndarray:
        if self.T_internal_request is None:
            return points
        T = self.T_internal_request
        return (points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)

    def origin_in(self, origin: np.ndarray) -> np.ndarray:
        T = self.matrix()
        return T[:3, :3] @ np.asarray(origin, np.float64) + T[:3, 3]

    def frame_out(self, frame_internal: np.ndarray) -> np.ndarray:
        """A 4×4 pose in the pipeline's frame → the same pose in the request's frame."""
        if self.T_internal_request is None:
            return np.asarray(frame_internal, np.float64)
        return invert_rigid(self.T_internal_request) @ np.asarray(frame_internal, np.float64)

    def describe(self) -> dict[str, Any]:
        return {"id": self.frame_id, "convention": self.convention, "T_internal_request": self.matrix().tolist()}


def invert_rigid(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def rotation_up(up: np.ndarray, convention: str) -> np.ndarray:
    """The rotation taking ``up`` (sensor frame) to +z and the sensor's viewing direction as close to +y as
    possible (its image-up direction when it looks straight along ``up``)."""
    norm = float(np.linalg.norm(up))
    if not np.isfinite(norm) or norm < 1e-9:
        raise BadInputError("up: must be a non-zero direction, e.g. [0, -1, 0] for a level optical camera")
    u = np.asarray(up, np.float64) / norm
    forward = _FORWARD[convention]
    f = forward - (forward @ u) * u
    if np.linalg.norm(f) < 1e-3:  # looking straight up or down: the image's up direction stands in
        f = _IMAGE_UP[convention] - (_IMAGE_UP[convention] @ u) * u
    f /= np.linalg.norm(f)
    return np.stack([np.cross(f, u), f, u])  # rows: right, forward, up


def sensor_frame(
    convention: str | None, T_world_sensor: np.ndarray | None, up: np.ndarray | None, frame_id: str | None
) -> SensorFrame:
    """The :class:`SensorFrame` of a request's (validated) fields; :class:`BadInputError` (422) for contradictory
    ones."""
    conv = convention or "z_up"
    if conv not in CONVENTIONS:
        raise BadInputError(f"frame_convention: {convention!r} is unknown; use one of {', '.join(CONVENTIONS)}")
    if T_world_sensor is not None and up is not None:
        raise BadInputError(
            "send either T_world_sensor (the sensor pose in a z-up world) or up (the up direction), not both"
        )
    T: np.ndarray | None = None
    if T_world_sensor is not None:
        T = np.asarray(T_world_sensor, np.float64)
    elif up is not None:
        T = np.eye(4)
        T[:3, :3] = rotation_up(np.asarray(up, np.float64), conv)
    elif conv == "optical":
        T = np.eye(4)
        T[:3, :3] = R_ZUP_OPTICAL
    if T is not None and np.allclose(T, np.eye(4), atol=1e-12):
        T = None
    return SensorFrame(conv, T, frame_id)


# ---- waypoint timing ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SpeedModel:
    speed_m_s: float = 0.1
    angular_speed_rad_s: float = 0.5
    gripper_change_s: float = 0.5


def time_from_start(traj: Trajectory, model: SpeedModel) -> np.ndarray:
    """Seconds from the first waypoint to each waypoint under the constant-speed ``model`` (module docstring)."""
    pos = np.asarray(traj.positions, np.float64)
    q = np.asarray(traj.orientations, np.float64)
    if len(pos) < 2:
        return np.zeros(len(pos))
    dist = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    qn = q / np.linalg.norm(q, axis=1, keepdims=True)
    dot = np.clip(np.abs(np.sum(qn[1:] * qn[:-1], axis=1)), 0.0, 1.0)
    angle = 2.0 * np.arccos(dot)
    step = np.maximum(dist / model.speed_m_s, angle / model.angular_speed_rad_s)
    step = step + model.gripper_change_s * (np.diff(np.asarray(traj.gripper)) != 0)
    return np.concatenate([[0.0], np.cumsum(step)])
