"""Response schemas (the OpenAPI contract the client and the fuzz tests share). Routes build plain dicts of
this shape and return them without re-validation (cheaper on the hot path)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel


class WaypointOut(BaseModel):
    gripper: Literal["open", "closed", "holding"]
    position: list[float]
    orientation: list[float]  # xyzw
    time_from_start: float | None = None  # seconds (service.frames.time_from_start); inference answers only


class SourceOut(BaseModel):
    object_id: str
    part_name: str | None
    instruction: str | None


class FitOut(BaseModel):
    """How well the hit's library part fits the observed segment at ``transform`` (service.execution)."""

    method: Literal["none", "icp"]
    fitness: float | None  # fraction of segment points within the inlier distance of the library part
    rmse: float | None  # m, of those inliers
    refined: bool  # icp moved the frame (False: the candidate's frame was kept)
    initial_fitness: float | None
    initial_rmse: float | None
    reason: str | None = None  # why the frame was not refined


class GraspFitOut(BaseModel):
    """What fitting the trajectory to the segment changed (DME_FIT_GRASP; dme.geometry.grasp_fit)."""

    turn_aligned: bool  # the turn's rotation replaced by its twist about the part's axis
    twist_deg: float  # that twist over the contact phase
    lowered_m: float  # how far the turn's trajectory was lowered onto the part (m)


class TrajectoryHit(BaseModel):
    id: int
    score: float  # the embedding's similarity; with lang_fusion > 0 the fused score (index_builder.language_fusion)
    demo_id: str
    source: SourceOut
    waypoints_part: list[WaypointOut]
    waypoints_scene: list[WaypointOut]
    risk: float | None = None  # decode=mbr: expected DTW-MT under the consensus weights
    # scene route only: the 4×4 (row-major) that mapped waypoints_part to waypoints_scene, its fit, and the unit
    # approach direction in the request's frame (tool x axis at the first closing waypoint)
    transform: list[list[float]] | None = None
    fit: FitOut | None = None
    approach: list[float] | None = None
    grasp_fit: GraspFitOut | None = None  # scene route with DME_FIT_GRASP: waypoints_part is the fitted trajectory


class Confidence(BaseModel):
    top_score: float | None
    gap: float | None


class PartInferenceOut(BaseModel):
    instruction: str
    trajectories: list[TrajectoryHit]
    confidence: Confidence
    transform: list[list[float]]
    frame_id: str | None = None  # the request's, echoed
    decode: str = "argmax"
    lang_fusion: float = 0.0  # the language-fusion weight used (0: the embedding's similarity alone)
    fusion_language: str = "bow"
    motion_intent: float = 0.0  # the motion-intent weight used (index_builder.motion_intent; 0: off)
    artifact_version: str
    timings_ms: dict[str, float]


class SegmentOut(BaseModel):
    point_indices: list[int]
    n_points: int
    bbox_min: list[float]
    bbox_max: list[float]
    frame: list[list[float]]
    score: float | None


class CandidateOut(BaseModel):
    """A runner-up segment (``alternatives`` > 0): box axis-aligned in the request's frame, score on the chosen
    segment's scale."""

    n_points: int
    bbox_min: list[float]
    bbox_max: list[float]
    score: float


class StepOut(BaseModel):
    instruction: str
    segment: SegmentOut
    trajectories: list[TrajectoryHit]
    confidence: Confidence
    transform: list[list[float]]
    candidates: list[CandidateOut] | None = None  # with alternatives > 0, best first


class FrameOut(BaseModel):
    """The frame every pose, box and point of the answer is in: the request's own (``id`` = its frame_id)."""

    id: str | None
    convention: str
    T_internal_request: list[list[float]]  # the request's frame → the z-up frame the pipeline used


class SceneInferenceOut(BaseModel):
    steps: list[StepOut]
    frame: FrameOut
    frame_id: str | None = None
    decode: str = "argmax"
    refine: str = "none"
    fit_grasp: bool = False
    lang_fusion: float = 0.0
    fusion_language: str = "bow"
    motion_intent: float = 0.0
    artifact_version: str
    timings_ms: dict[str, float]


class LibraryTrajectoryOut(BaseModel):
    id: int
    demo_id: str
    pair_id: int
    source: SourceOut
    waypoints: list[WaypointOut]  # 15 normalised waypoints, part frame
    raw_waypoints: list[WaypointOut]  # as demonstrated, part frame
    artifact_version: str


class IndexOut(BaseModel):
    artifact_version: str
    format_version: int
    created_utc: str | None
    path: str
    counts: dict[str, int]
    index: dict[str, object]
    dataset: dict[str, object]
    packages: dict[str, str]
    segments: bool
    embed_precision: str = "fp32"  # DME_EMBED_PRECISION in use for the query embedding


class HealthOut(BaseModel):
    status: str


class ReadyOut(BaseModel):
    ready: bool
    artifact_version: str | None = None
    detail: str | None = None


class ReloadIn(BaseModel):
    artifact: str | None = None  # default: the configured DME_ARTIFACT path


class ReloadOut(BaseModel):
    artifact_version: str
    previous_version: str | None
    path: str
    trajectories: int
    # several workers (dme serve --workers N): the version each serves after the reload (pid → version)
    workers: dict[str, str] | None = None


class ErrorOut(BaseModel):
    detail: str
