"""Typed results (dataclasses) parsed from the service's JSON."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Waypoints:
    """A trajectory as arrays: gripper ("open"/"closed"/"holding"), positions (n,3) m, orientations (n,4) xyzw."""

    gripper: tuple[str, ...]
    positions: np.ndarray
    orientations: np.ndarray
    time_from_start: np.ndarray | None = None  # (n,) seconds, the server's constant-speed model (inference only)

    @classmethod
    def from_json(cls, items: list[dict[str, Any]]) -> Waypoints:
        times = [w.get("time_from_start") for w in items]
        return cls(
            tuple(w["gripper"] for w in items),
            np.asarray([w["position"] for w in items], np.float64).reshape(-1, 3),
            np.asarray([w["orientation"] for w in items], np.float64).reshape(-1, 4),
            np.asarray(times, np.float64) if items and None not in times else None,
        )

    def __len__(self) -> int:
        return len(self.gripper)


@dataclass(frozen=True)
class Source:
    object_id: str
    part_name: str | None
    instruction: str | None


@dataclass(frozen=True)
class Fit:
    """How well the retrieved demo's library part fits the observed segment at the hit's ``transform``."""

    method: str  # "none" (the segment's frame, scored) or "icp" (refined by ICP)
    fitness: float | None  # fraction of segment points near the library part (None: the server cannot tell)
    rmse: float | None  # m, of those points
    refined: bool
    initial_fitness: float | None = None
    initial_rmse: float | None = None
    reason: str | None = None

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Fit:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


@dataclass(frozen=True)
class GraspFit:
    """What the server changed to fit the trajectory to the observed part (its ``DME_FIT_GRASP``)."""

    turn_aligned: bool  # the turn's rotation replaced by its twist about the part's axis
    twist_deg: float
    lowered_m: float  # how far the turn's trajectory was lowered onto the part

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> GraspFit:
        return cls(bool(d["turn_aligned"]), float(d["twist_deg"]), float(d["lowered_m"]))


@dataclass(frozen=True)
class TrajectoryHit:
    id: int
    score: float
    demo_id: str
    source: Source
    waypoints_part: Waypoints
    waypoints_scene: Waypoints
    # scene answers: the 4×4 that mapped waypoints_part to waypoints_scene, its fit, the unit approach direction
    transform: np.ndarray | None = None
    fit: Fit | None = None
    approach: np.ndarray | None = None
    grasp_fit: GraspFit | None = None  # None: the server does not fit trajectories (waypoints_part: the library's)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> TrajectoryHit:
        return cls(
            int(d["id"]),
            float(d["score"]),
            d["demo_id"],
            Source(**d["source"]),
            Waypoints.from_json(d["waypoints_part"]),
            Waypoints.from_json(d["waypoints_scene"]),
            None if d.get("transform") is None else np.asarray(d["transform"], np.float64),
            None if d.get("fit") is None else Fit.from_json(d["fit"]),
            None if d.get("approach") is None else np.asarray(d["approach"], np.float64),
            None if d.get("grasp_fit") is None else GraspFit.from_json(d["grasp_fit"]),
        )


@dataclass(frozen=True)
class Confidence:
    top_score: float | None
    gap: float | None  # first minus second similarity; small → ambiguous


@dataclass(frozen=True)
class Segment:
    point_indices: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    frame: np.ndarray  # T_scene_part, 4×4
    score: float | None


@dataclass(frozen=True)
class PartResult:
    instruction: str
    trajectories: list[TrajectoryHit]
    confidence: Confidence
    transform: np.ndarray  # 4×4 part → scene
    artifact_version: str
    timings_ms: dict[str, float]

    @property
    def best(self) -> TrajectoryHit:
        return self.trajectories[0]

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PartResult:
        return cls(
            d["instruction"],
            [TrajectoryHit.from_json(t) for t in d["trajectories"]],
            Confidence(**d["confidence"]),
            np.asarray(d["transform"], np.float64),
            d["artifact_version"],
            dict(d["timings_ms"]),
        )


@dataclass(frozen=True)
class StepResult:
    instruction: str
    segment: Segment
    trajectories: list[TrajectoryHit]
    confidence: Confidence
    transform: np.ndarray

    @property
    def best(self) -> TrajectoryHit:
        return self.trajectories[0]

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> StepResult:
        s = d["segment"]
        seg = Segment(
            np.asarray(s["point_indices"], np.int64),
            np.asarray(s["bbox_min"], np.float64),
            np.asarray(s["bbox_max"], np.float64),
            np.asarray(s["frame"], np.float64),
            s.get("score"),
        )
        return cls(
            d["instruction"],
            seg,
            [TrajectoryHit.from_json(t) for t in d["trajectories"]],
            Confidence(**d["confidence"]),
            np.asarray(d["transform"], np.float64),
        )


@dataclass(frozen=True)
class SceneResult:
    steps: list[StepResult]
    artifact_version: str
    timings_ms: dict[str, float]
    frame_id: str | None = None  # the request's, echoed; every pose and box is in the request's frame
    frame_convention: str = "z_up"
    refine: str = "none"  # the pose refinement the server applied
    fit_grasp: bool = False  # whether the server fitted the trajectories to the observed parts

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SceneResult:
        frame = d.get("frame") or {}
        return cls(
            [StepResult.from_json(s) for s in d["steps"]],
            d["artifact_version"],
            dict(d["timings_ms"]),
            d.get("frame_id"),
            frame.get("convention", "z_up"),
            d.get("refine", "none"),
            bool(d.get("fit_grasp", False)),
        )


@dataclass(frozen=True)
class LibraryTrajectory:
    id: int
    demo_id: str
    pair_id: int
    source: Source
    waypoints: Waypoints
    raw_waypoints: Waypoints
    artifact_version: str

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> LibraryTrajectory:
        return cls(
            int(d["id"]),
            d["demo_id"],
            int(d["pair_id"]),
            Source(**d["source"]),
            Waypoints.from_json(d["waypoints"]),
            Waypoints.from_json(d["raw_waypoints"]),
            d["artifact_version"],
        )


@dataclass(frozen=True)
class IndexInfo:
    artifact_version: str
    format_version: int
    created_utc: str | None
    path: str
    counts: dict[str, int]
    index: dict[str, Any]
    dataset: dict[str, Any]
    packages: dict[str, str]
    segments: bool

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> IndexInfo:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


@dataclass(frozen=True)
class ReloadResult:
    artifact_version: str
    previous_version: str | None
    path: str
    trajectories: int
    workers: dict[str, str] | None = None  # several server workers: the version each serves (pid → version)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ReloadResult:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})
