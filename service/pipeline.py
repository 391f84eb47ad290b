"""The inference pipeline the routes call: inputs → micro-batched embedding + search → response documents.

Part route: part points (part frame) + instruction → trajectories. Scene route: scene points (sensor frame)
+ instruction(s) → candidate segments → ranking → per step the chosen part → the part route → trajectories
mapped into the scene frame with the part's 4×4 frame ``T_scene_part``.
"""

from __future__ import annotations

import asyncio
import time
import weakref
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

from dme.data.types import Trajectory
from dme.evaluation.decoding import DEFAULT_MBR_TEMPERATURE
from dme.language import tokenize
from dme.trajectory import transform
from index_builder.artifact import Artifact
from index_builder.errors import NoCandidateError
from index_builder.inputs import part_inputs
from service.batching import MicroBatcher
from service.decoding import check_decode, mbr_rank
from service.frames import SensorFrame, SpeedModel, sensor_frame, time_from_start
from service.payloads import CloudRequest


class Timer:
    """Per-stage wall-clock timings in milliseconds."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self._last = self.t0
        self.ms: dict[str, float] = {}

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.ms[stage] = self.ms.get(stage, 0.0) + (now - self._last) * 1000.0
        self._last = now

    def add(self, other: Timer) -> None:
        """Add ``other``'s stage times to these (a sub-request's); this timer's next lap starts now."""
        for stage, ms in other.ms.items():
            self.ms[stage] = self.ms.get(stage, 0.0) + ms
        self._last = time.perf_counter()

    def total(self) -> dict[str, float]:
        return {
            **{k: round(v, 3) for k, v in self.ms.items()},
            "total": round((time.perf_counter() - self.t0) * 1e3, 3),
        }


def waypoints_json(traj: Trajectory, times: np.ndarray | None = None) -> list[dict[str, Any]]:
    """The waypoint dicts, each with its ``time_from_start`` (seconds, :func:`service.frames.time_from_start`)."""
    out = traj.to_dicts()
    if times is not None:
        for wp, t in zip(out, times.tolist(), strict=True):
            wp["time_from_start"] = round(t, 6)
    return out


class HitCache:
    """Per artifact, the pre-serialised parts of the response records (``orjson.Fragment``): each library
    trajectory's source and its 15 waypoints in the part frame, and in the scene frame for the most recently used
    frames (the identity of a part request without ``frame`` is always one of them). Used on the event loop only."""

    MAX_SCENE = 4096  # (row, frame) entries kept; the oldest half is dropped when full

    def __init__(self, artifact: Artifact, speed: SpeedModel | None = None) -> None:
        self.artifact = artifact
        self.speed = speed or SpeedModel()
        self.part: dict[int, tuple[orjson.Fragment, orjson.Fragment]] = {}
        self.scene: dict[tuple[int, bytes], orjson.Fragment] = {}
        self.times: dict[int, np.ndarray] = {}

    def waypoint_times(self, row: int) -> np.ndarray:
        t = self.times.get(row)
        if t is None:
            t = self.times[row] = time_from_start(self.artifact.library.normalized_trajectory(row), self.speed)
        return t

    def record(self, row: int) -> tuple[orjson.Fragment, orjson.Fragment]:
        """(source, waypoints_part) JSON of library row ``row``."""
        hit = self.part.get(row)
        if hit is None:
            entry = self.artifact.library.entries[row]
            source = {"object_id": entry.object_id, "part_name": entry.part_name, "instruction": entry.instruction}
            traj = self.artifact.library.normalized_trajectory(row)
            wps = waypoints_json(traj, self.waypoint_times(row))
            hit = (orjson.Fragment(orjson.dumps(source)), orjson.Fragment(orjson.dumps(wps)))
            self.part[row] = hit
        return hit

    def trajectory_waypoints(self, traj: Trajectory) -> orjson.Fragment:
        """The waypoints JSON of a trajectory that is not the library's as stored (one fitted to the observed part,
        :mod:`service.execution`), timed by its own moves; not kept."""
        return orjson.Fragment(orjson.dumps(waypoints_json(traj, time_from_start(traj, self.speed))))

    def scene_waypoints(self, row: int, frame: np.ndarray) -> orjson.Fragment:
        key = (row, np.ascontiguousarray(frame, np.float64).tobytes())
        hit = self.scene.get(key)
        if hit is None:
            traj = self.artifact.library.normalized_trajectory(row)
            hit = orjson.Fragment(orjson.dumps(waypoints_json(transform(traj, frame), self.waypoint_times(row))))
            if len(self.scene) >= self.MAX_SCENE:
                for old in list(self.scene)[: self.MAX_SCENE // 2]:
                    del self.scene[old]
            self.scene[key] = hit
        return hit


_HIT_CACHES: weakref.WeakKeyDictionary[Artifact, dict[SpeedModel, HitCache]] = weakref.WeakKeyDictionary()


def hit_cache(artifact: Artifact, speed: SpeedModel | None = None) -> HitCache:
    speed = speed or SpeedModel()
    caches = _HIT_CACHES.setdefault(artifact, {})
    cache = caches.get(speed)
    if cache is None:
        cache = caches[speed] = HitCache(artifact, speed)
    return cache


def trajectory_hits(
    artifact: Artifact, scores: np.ndarray, ids: np.ndarray, frame: np.ndarray, speed: SpeedModel | None = None
) -> list[dict[str, Any]]:
    """Response records of the retrieved trajectories, 15 waypoints in the part and in the scene frame (the
    waypoint lists and the source are ``orjson.Fragment``: serialise the document with :func:`dumps`)."""
    lib = artifact.library
    cache = hit_cache(artifact, speed)
    out = []
    for s, i in zip(scores.tolist(), ids.tolist(), strict=True):
        if i < 0:
            continue
        row = lib.row_of[int(i)]
        source, part_wps = cache.record(row)
        out.append(
            {
                "id": int(i),
                "score": float(s),
                "demo_id": lib.entries[row].demo_id,
                "source": source,
                "waypoints_part": part_wps,
                "waypoints_scene": cache.scene_waypoints(row, frame),
            }
        )
    return out


def search_k(artifact: Artifact, k: int, decode: str, lang_fusion: float = 0.0, motion_intent: float = 0.0) -> int:
    """How many to retrieve: ``k`` (argmax), the whole library (mbr weighs every trajectory), or what language
    fusion and the motion-intent term re-score (:func:`index_builder.language_fusion.fusion_k`: the library up to
    4,096)."""
    if decode == "mbr":
        return len(artifact.library)
    if lang_fusion > 0 or motion_intent > 0:
        from index_builder.language_fusion import fusion_k

        return max(k, fusion_k(artifact))
    return k


async def fused(
    artifact: Artifact,
    scores: np.ndarray,
    ids: np.ndarray,
    instruction: str,
    lang_fusion: float,
    fusion_language: str,
    executor: Executor,
    timer: Timer,
    motion_intent: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The retrieval re-scored by language fusion and the motion-intent term (:mod:`index_builder.language_fusion`,
    :mod:`index_builder.motion_intent`; on ``executor``: the sentence encoder may run), or as it is with both
    weights 0."""
    if lang_fusion <= 0 and motion_intent <= 0:
        return scores, ids
    from index_builder.language_fusion import fuse_retrieved

    loop = asyncio.get_running_loop()
    out = await loop.run_in_executor(
        executor, fuse_retrieved, artifact, scores, ids, instruction, lang_fusion, fusion_language, motion_intent
    )
    timer.lap("fusion")
    return out


async def decoded_hits(
    artifact: Artifact,
    scores: np.ndarray,
    ids: np.ndarray,
    k: int,
    frame: np.ndarray,
    speed: SpeedModel | None,
    decode: str,
    temperature: float,
    executor: Executor,
) -> list[dict[str, Any]]:
    """The top ``k`` records by similarity (argmax) or by least Bayes risk (mbr, each with its ``risk``; the
    (n,) × (n, n) product runs on ``executor``, off the event loop)."""
    if decode != "mbr":
        return trajectory_hits(artifact, scores[:k], ids[:k], frame, speed)
    loop = asyncio.get_running_loop()
    s, i, risk = await loop.run_in_executor(executor, mbr_rank, artifact, scores, ids, k, temperature)
    hits = trajectory_hits(artifact, s, i, frame, speed)
    for hit, r in zip(hits, risk.tolist(), strict=True):
        hit["risk"] = r
    return hits


def dumps(doc: Any) -> bytes:
    """The compact UTF-8 JSON of a response document (orjson: the same values as ``json.dumps``; it writes
    NaN/inf as null where Starlette's JSONResponse would fail the request)."""
    return orjson.dumps(doc)


def confidence(scores: np.ndarray) -> dict[str, float | None]:
    """The gap between the first and second similarity: small → ambiguous, the robot may ask for help."""
    s = [float(v) for v in scores.tolist()]
    return {"top_score": s[0] if s else None, "gap": (s[0] - s[1]) if len(s) > 1 else None}


async def retrieve(
    artifact: Artifact,
    batcher: MicroBatcher,
    executor: Executor,
    part_points: np.ndarray,
    instruction: str,
    k: int,
    timer: Timer,
    scene_points: np.ndarray | None = None,
    sensor_origin: np.ndarray | None = None,
    inline_max_points: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """(scores, ids) of the top k (at least 2 are searched so a confidence gap exists). Inputs of a part of at
    most ``inline_max_points`` points without scene context are computed on the event loop, others on
    ``executor``."""
    tokens = tokenize(instruction)
    if scene_points is None and len(part_points) <= inline_max_points:
        # a small part without scene context costs ~0.3 ms: less than handing it to a thread and taking the GIL
        # back (the event loop would wait out the other thread's GIL switch interval on every socket call)
        pc, bow = part_inputs(artifact.model, part_points, tokens)
    else:
        pc, bow = await asyncio.get_running_loop().run_in_executor(
            executor, part_inputs, artifact.model, part_points, tokens, scene_points, sensor_origin
        )
    timer.lap("inputs")
    kk = min(max(k, 2), len(artifact.library))
    scores, ids = await batcher.submit(artifact, pc, bow, kk)
    timer.lap("embed_search")
    return scores, ids


async def infer_part(
    artifact: Artifact,
    batcher: MicroBatcher,
    executor: Executor,
    points: np.ndarray,
    instruction: str,
    k: int,
    frame: np.ndarray | None,
    timer: Timer,
    inline_max_points: int = 0,
    speed: SpeedModel | None = None,
    frame_id: str | None = None,
    decode: str = "argmax",
    mbr_temperature: float = DEFAULT_MBR_TEMPERATURE,
    lang_fusion: float = 0.0,
    fusion_language: str = "bow",
    motion_intent: float = 0.0,
) -> dict[str, Any]:
    T = np.eye(4) if frame is None else frame
    check_decode(artifact, decode)
    scores, ids = await retrieve(
        artifact, batcher, executor, points, instruction, search_k(artifact, k, decode, lang_fusion, motion_intent),
        timer, inline_max_points=inline_max_points,
    )  # fmt: skip
    scores, ids = await fused(
        artifact, scores, ids, instruction, lang_fusion, fusion_language, executor, timer, motion_intent
    )
    doc = {
        "instruction": instruction,
        "trajectories": await decoded_hits(artifact, scores, ids, k, T, speed, decode, mbr_temperature, executor),
        "confidence": confidence(scores),
        "transform": T.tolist(),
        "frame_id": frame_id,
        "decode": decode,
        "lang_fusion": lang_fusion,
        "fusion_language": fusion_language,
        "motion_intent": motion_intent,
        "artifact_version": artifact.version,
    }
    timer.lap("respond")
    doc["timings_ms"] = timer.total()
    return doc


# ---- scene route ---------------------------------------------------------------------------------------------


def segment_record(
    indices: np.ndarray,
    scene_points: np.ndarray,
    frame: np.ndarray,
    score: float | None,
    rows: np.ndarray | None = None,
) -> dict:
    """The segment in the request's terms: ``scene_points`` in the request's frame, ``frame`` mapped to it, and
    ``rows`` (the request row of each point, when NaN/inf rows were dropped) for the point indices."""
    pts = scene_points[indices]
    return {
        "point_indices": (indices if rows is None else rows[indices]).astype(int).tolist(),
        "n_points": len(indices),
        "bbox_min": pts.min(axis=0).astype(float).tolist(),
        "bbox_max": pts.max(axis=0).astype(float).tolist(),
        "frame": np.asarray(frame, float).tolist(),
        "score": score,
    }


def candidate_box(indices: np.ndarray, scene_points: np.ndarray, score: float) -> dict[str, Any]:
    """A runner-up segment, small: its size, axis-aligned box in the request's frame and ranking score."""
    pts = scene_points[indices]
    return {
        "n_points": len(indices),
        "bbox_min": pts.min(axis=0).astype(float).tolist(),
        "bbox_max": pts.max(axis=0).astype(float).tolist(),
        "score": float(score),
    }


async def infer_scene(
    artifact: Artifact,
    batcher: MicroBatcher,
    executor: Executor,
    seg_executor: Executor,
    points: np.ndarray,
    instructions: Sequence[str],
    k: int,
    sensor_origin: np.ndarray | None,
    timer: Timer,
    sensor: SensorFrame | None = None,
    rows: np.ndarray | None = None,
    speed: SpeedModel | None = None,
    decode: str = "argmax",
    mbr_temperature: float = DEFAULT_MBR_TEMPERATURE,
    alternatives: int = 0,
    refine: str = "none",
    segmentation_threads: int = 1,
    lang_fusion: float = 0.0,
    fusion_language: str = "bow",
    motion_intent: float = 0.0,
    fit_grasp: bool = False,
) -> dict[str, Any]:
    """``points`` and ``sensor_origin`` in the request's frame; ``sensor`` maps them into the z-up frame the
    pipeline works in, and the answer back (:mod:`service.frames`); ``rows``: see :func:`segment_record`.
    ``alternatives`` > 0: each step also lists that many runner-up candidates (``candidates``: boxes, scores);
    ``segmentation_threads``: the threads of one request's segmentation and ranking (``DME_SEGMENTATION_THREADS``).
    ``refine``: pose refinement of each hit's frame, and its executor fields (:mod:`service.execution`);
    ``lang_fusion``, ``fusion_language``, ``motion_intent``: the retrieval's re-scoring (:func:`fused`);
    ``fit_grasp``: each trajectory fitted to the segment (:mod:`service.execution`, ``DME_FIT_GRASP``)."""
    from service import execution, segmenter

    loop = asyncio.get_running_loop()
    sensor = sensor or SensorFrame()
    check_decode(artifact, decode)
    request_points = points
    # the sensor sits at the origin of its own frame unless told otherwise (with T_world_sensor: at T's translation)
    origin = sensor.origin_in(np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, float))
    points = sensor.points_in(points)
    candidates = await loop.run_in_executor(
        seg_executor, segmenter.candidates, points, origin, artifact, segmentation_threads
    )
    timer.lap("segmentation")
    if not candidates:
        raise NoCandidateError(
            "no part-sized segment found in the scene; send a cloud of the appliance (metres, sensor frame)"
        )
    runners_up = None
    if alternatives > 0:  # the same choice, plus the runners-up of the same ranking pass
        choices, runners_up = await loop.run_in_executor(
            seg_executor, segmenter.choose_with_alternatives, artifact, candidates, points, origin,
            list(instructions), alternatives, segmentation_threads,
        )  # fmt: skip
    else:
        choices = await loop.run_in_executor(
            seg_executor, segmenter.choose, artifact, candidates, points, origin, list(instructions),
            segmentation_threads,
        )  # fmt: skip
    timer.lap("ranking")
    steps = []
    for n, (instruction, (cand, score)) in enumerate(zip(instructions, choices, strict=True)):
        step_timer = Timer()
        part_pts, scene_pts_part, origin_part = segmenter.part_frame_inputs(cand, points, origin)
        scores, ids = await retrieve(
            artifact, batcher, executor, part_pts, instruction,
            search_k(artifact, k, decode, lang_fusion, motion_intent), step_timer, scene_pts_part, origin_part,
        )  # fmt: skip
        scores, ids = await fused(
            artifact, scores, ids, instruction, lang_fusion, fusion_language, executor, step_timer, motion_intent
        )  # fmt: skip
        timer.add(step_timer)
        frame_out = sensor.frame_out(cand.frame)
        hits = await decoded_hits(artifact, scores, ids, k, frame_out, speed, decode, mbr_temperature, executor)
        frames = await loop.run_in_executor(
            executor, execution.registrations, artifact, hits, cand, points, refine, fit_grasp
        )
        execution.annotate(artifact, hits, frames, sensor, hit_cache(artifact, speed), fit_grasp)
        timer.lap("refine")
        steps.append(
            {
                "instruction": instruction,
                "segment": segment_record(cand.indices, request_points, frame_out, score, rows),
                "trajectories": hits,
                "confidence": confidence(scores),
                "transform": frame_out.tolist(),
            }
        )
        if runners_up is not None:
            steps[-1]["candidates"] = [candidate_box(c.indices, request_points, s) for c, s in runners_up[n]]
    timer.lap("respond")
    return {
        "steps": steps,
        "frame": sensor.describe(),
        "frame_id": sensor.frame_id,
        "decode": decode,
        "refine": refine,
        "fit_grasp": fit_grasp,
        "lang_fusion": lang_fusion,
        "fusion_language": fusion_language,
        "motion_intent": motion_intent,
        "artifact_version": artifact.version,
        "timings_ms": timer.total(),
    }


# ---- the pipeline bound to a runtime ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Pipeline:
    """The inference pipeline of one request: the artifact it was admitted with, bound to the runtime's batcher,
    executors and settings (:meth:`service.runtime.Runtime.pipeline`); the routes hand it a parsed request."""

    artifact: Artifact
    batcher: MicroBatcher
    executor: Executor
    seg_executor: Executor
    speed: SpeedModel | None
    inline_max_points: int
    mbr_temperature: float
    segmentation_threads: int
    default_refine: str
    default_decode: str = "argmax"
    default_lang_fusion: float = 0.0
    fusion_language: str = "bow"
    default_motion_intent: float = 0.0
    fit_grasp: bool = False

    def motion_intent(self, req: CloudRequest) -> float:
        """The request's motion-intent weight, or the server's default (``DME_MOTION_INTENT``)."""
        return self.default_motion_intent if req.motion_intent is None else req.motion_intent

    def lang_fusion(self, req: CloudRequest) -> float:
        """The request's language-fusion weight, or the server's default."""
        return self.default_lang_fusion if req.lang_fusion is None else req.lang_fusion

    async def part(self, req: CloudRequest, timer: Timer) -> dict[str, Any]:
        """The part route's answer to ``req`` (its points in the part frame)."""
        return await infer_part(
            self.artifact, self.batcher, self.executor, req.points, req.instructions[0], req.k, req.frame, timer,
            inline_max_points=self.inline_max_points, speed=self.speed, frame_id=req.frame_id,
            decode=req.decode or self.default_decode,
            mbr_temperature=self.mbr_temperature,
            lang_fusion=self.lang_fusion(req), fusion_language=self.fusion_language,
            motion_intent=self.motion_intent(req),
        )  # fmt: skip

    async def scene(self, req: CloudRequest, timer: Timer, alternatives: int = 0) -> dict[str, Any]:
        """The scene route's answer to ``req`` (a scene cloud in the request's frame)."""
        return await infer_scene(
            self.artifact, self.batcher, self.executor, self.seg_executor, req.points, req.instructions, req.k,
            req.sensor_origin, timer, sensor_frame(req.frame_convention, req.T_world_sensor, req.up, req.frame_id),
            req.rows, self.speed, req.decode or self.default_decode, self.mbr_temperature, alternatives,
            refine=req.refine or self.default_refine, segmentation_threads=self.segmentation_threads,
            lang_fusion=self.lang_fusion(req), fusion_language=self.fusion_language,
            motion_intent=self.motion_intent(req), fit_grasp=self.fit_grasp,
        )  # fmt: skip
