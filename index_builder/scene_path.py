"""The scene path without HTTP: segmentation → candidate ranking → part-frame inputs → embedding + FAISS search.

The service's scene route (``service/pipeline.py`` through ``service/segmenter.py``) and ``dme evaluate-scenes``
both call these functions, so the evaluation's numbers are the service's::

    from index_builder.scene_path import segment, choose, part_frame_inputs, retrieve_numpy
    cands = segment(points, origin)                                  # list of dme.segmentation Candidate
    (cand, score), = choose(artifact, cands, points, origin, ["pull the handle"])
    part_pts, others, origin_part = part_frame_inputs(cand, points, origin)
    scores, ids = retrieve_numpy(artifact, part_pts, "pull the handle", 1, others, origin_part)
    row = artifact.library.row_of[int(ids[0])]
    reg = refine_frame(artifact, row, cand, points, "icp")
    reg.transform, reg.fitness, reg.rmse   # the frame mapping the retrieved part-frame trajectory into the scene
    traj, fit = fitted_trajectory(artifact, row, cand, points, reg.transform, GraspFitConfig())  # to the segment
    transform(traj, reg.transform)          # the trajectory to execute, scene frame

Run the tests: ``pytest tests/index_builder/test_scene_path.py``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dme.language import tokenize
from index_builder.artifact import Artifact, ArtifactError, load_artifact
from index_builder.inputs import part_inputs

if TYPE_CHECKING:
    from dme.data.types import Trajectory
    from dme.geometry.grasp_fit import GraspFitConfig, GraspFitInfo
    from dme.geometry.registration import Registration


class NoSegmentDatabaseError(ArtifactError):
    """The artifact was built without segments, so it cannot rank the candidates of a scene."""


def load_scene_artifact(path: str | Path, model_loader: str = "") -> Artifact:
    """An artifact for the scene path: its model loaded by ``module:function`` when given (tests), and refused
    (SystemExit with the reason) when it has no segment database."""
    loader = None
    if model_loader:
        module, _, func = model_loader.partition(":")
        loader = getattr(importlib.import_module(module), func)
    artifact = load_artifact(path, loader)
    if artifact.segments is None:
        raise SystemExit(f"{path}: the artifact has no segment database; rebuild it with segments")
    return artifact


def segment(
    points: np.ndarray, sensor_origin: np.ndarray, threads: int = 1, artifact: Artifact | None = None
) -> list[Any]:
    """Part candidates of a scene cloud (metres, sensor frame) with the segmentation the artifact's segment
    database was built with (the candidates it ranks must come from the same one; the default for an artifact
    without it)."""
    from dme.segmentation.candidates import SegmentationConfig, generate_candidates

    db = None if artifact is None else artifact.segments
    base = db.segmentation if db is not None and db.segmentation is not None else SegmentationConfig()
    cfg = replace(base, threads=max(1, int(threads)), max_points=max(len(points), 1))
    return generate_candidates(points, sensor_origin=sensor_origin, config=cfg).candidates


def choose(
    artifact: Artifact,
    cands: list[Any],
    points: np.ndarray,
    origin: np.ndarray,
    instructions: Sequence[str],
    threads: int = 1,
) -> list[tuple[Any, float]]:
    """The chosen candidate and its (renormalised) ranking score for each instruction, in step order; ``threads``
    for the candidates' grids."""
    db = artifact.segments
    if db is None:
        raise NoSegmentDatabaseError(
            f"artifact {artifact.version} has no segment database, so scenes cannot be segmented; "
            "send a pre-segmented part to /v1/infer/part or rebuild the artifact with segments"
        )
    if not instructions:
        return []
    if not cands:
        return [(None, 0.0) for _ in instructions]
    choices, _ = choose_with_probabilities(db, cands, points, origin, instructions, threads)
    return choices


def choose_with_probabilities(
    db: Any, cands: list[Any], points: np.ndarray, origin: np.ndarray, instructions: Sequence[str], threads: int = 1
) -> tuple[list[tuple[Any, float]], np.ndarray]:
    """:func:`choose`'s answer from segment database ``db`` and the (steps, C) renormalised scores it picked from
    (:func:`dme.segmentation.scoring.step_probabilities`); a cluster chosen for the face it holds comes back with the
    face's frame (:func:`dme.segmentation.scoring.framed_as_held_face`)."""
    from dme.segmentation.scoring import framed_as_held_face, step_probabilities

    tokens = [tokenize(t) for t in instructions]
    p = step_probabilities(points, cands, tokens, db, origin, threads=threads)
    best = p.argmax(axis=1)
    framed = framed_as_held_face(cands, p, best.tolist(), tokens, db.config)
    return [(c, float(p[k, b])) for k, (c, b) in enumerate(zip(framed, best.tolist(), strict=True))], p


def candidate_index(cands: Sequence[Any], cand: Any) -> int:
    """The position in ``cands`` of a candidate :func:`choose` returned (itself, or a copy re-framed on the face it
    holds: the same point rows)."""
    for i, c in enumerate(cands):
        if c is cand or c.indices is cand.indices:
            return i
    raise ValueError("candidate_index: the candidate is not one of these")


def part_frame_inputs(cand: Any, points: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(part points, the other scene points, the sensor origin), all in the candidate's part frame."""
    T = np.asarray(cand.frame, np.float64)
    R, t = T[:3, :3], T[:3, 3]
    keep = np.ones(len(points), bool)
    keep[cand.indices] = False
    others = ((points[keep].astype(np.float64) - t) @ R).astype(np.float32)
    origin_part = ((np.asarray(origin, np.float64) - t) @ R).astype(np.float32)
    return cand.part_points(), others, origin_part


REFINE_METHODS = ("none", "icp")  # pose refinement of the retrieved trajectory (dme.geometry.registration)


def refine_frame(
    artifact: Artifact, row: int, cand: Any, points: np.ndarray, method: str = "icp", config: Any = None
) -> Registration:
    """The frame to map library row ``row``'s trajectory into the scene with, as a
    :class:`dme.geometry.registration.Registration` of the row's library part to the observed segment
    ``points[cand.indices]``: for icp refined from ``cand.frame``; for none ``cand.frame`` with its fit score. The
    start with a NaN fit and a reason when the artifact's library has no part points."""
    if method not in REFINE_METHODS:
        raise ValueError(f"refine: {method!r} is unknown; use one of {', '.join(REFINE_METHODS)}")
    from dme.geometry.registration import Registration, evaluate_part_frame, refine_part_frame

    library_points = artifact.library.part_cloud(row)
    if library_points is None:
        nan = float("nan")
        reason = "the artifact's library has no part points (rebuild it, or scripts/add_part_points.py)"
        return Registration(np.asarray(cand.frame, np.float64), nan, nan, False, nan, nan, method, reason)
    if method == "none":
        return evaluate_part_frame(library_points, points[cand.indices], cand.frame, config)
    return refine_part_frame(library_points, points[cand.indices], cand.frame, config)


def fitted_trajectory(
    artifact: Artifact,
    row: int,
    cand: Any,
    points: np.ndarray,
    frame: np.ndarray | None = None,
    fit: GraspFitConfig | None = None,
) -> tuple[Trajectory, GraspFitInfo]:
    """Library row ``row``'s (normalised, part-frame) trajectory fitted to the observed segment
    ``points[cand.indices]`` seen in the part frame ``frame`` (default ``cand.frame``; a refined one from
    :func:`refine_frame`) by :func:`dme.geometry.grasp_fit.fit_to_part`: a turn about the part's axis, a grasp
    lowered onto the part. ``fit`` None: the library's trajectory as it is. Map the result with ``frame``."""
    from dme.geometry.grasp_fit import GraspFitInfo, fit_to_part

    traj = artifact.library.normalized_trajectory(row)
    if fit is None:
        return traj, GraspFitInfo()
    T = np.asarray(cand.frame if frame is None else frame, np.float64)
    segment_part = (np.asarray(points[cand.indices], np.float64) - T[:3, 3]) @ T[:3, :3]
    return fit_to_part(traj, segment_part, bool(getattr(cand, "panel", False)), fit)


def search_k(artifact: Artifact, k: int) -> int:
    """How many neighbours the service searches for a request of ``k`` (at least 2, for the confidence gap)."""
    return min(max(int(k), 2), len(artifact.library))


def retrieve_numpy(
    artifact: Artifact,
    part_points: np.ndarray,
    instruction: str,
    k: int,
    scene_points: np.ndarray | None = None,
    sensor_origin: np.ndarray | None = None,
    lang_fusion: float = 0.0,
    fusion_language: str = "bow",
    motion_intent: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(scores, ids) of the top :func:`search_k` library trajectories for one part, unbatched (the service's
    micro-batcher runs the same ``embed_pairs`` + ``Artifact.search`` on a batch of these inputs); with
    ``lang_fusion`` or ``motion_intent`` > 0 the library (up to :func:`~index_builder.language_fusion.fusion_k` of
    it) is searched and re-scored by :func:`index_builder.language_fusion.fuse_retrieved` (the fused scores come
    back)."""
    pc, bow = part_inputs(artifact.model, part_points, tokenize(instruction), scene_points, sensor_origin)
    q = np.ascontiguousarray(artifact.model.embed_pairs(pc[None], bow[None]), np.float32)
    if lang_fusion <= 0 and motion_intent <= 0:
        scores, ids = artifact.search(q, search_k(artifact, k))
        return scores[0], ids[0]
    from index_builder.language_fusion import fuse_retrieved, fusion_k

    scores, ids = artifact.search(q, max(search_k(artifact, k), fusion_k(artifact)))
    fused, fids = fuse_retrieved(artifact, scores[0], ids[0], instruction, lang_fusion, fusion_language, motion_intent)
    n = search_k(artifact, k)
    return fused[:n], fids[:n]
