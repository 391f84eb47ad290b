"""Scene segmentation for the service: candidate segments, ranking against the artifact's training-segment
database and the part-frame inputs of the chosen segment — thin wrappers of :mod:`index_builder.scene_path`
(shared with ``dme evaluate-scenes``); their errors are domain exceptions, answered by :mod:`service.errors`. Runs
on the service's segmentation pool (``DME_SEGMENTATION_WORKERS`` threads); ``threads`` is the work's own threads
within one request (Open3D's, and the candidates' grids: ``DME_SEGMENTATION_THREADS``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from index_builder import scene_path


def candidates(points: np.ndarray, sensor_origin: np.ndarray, artifact: Any = None, threads: int = 1) -> list[Any]:
    return scene_path.segment(points, sensor_origin, threads=threads, artifact=artifact)


def choose(
    artifact: Any, cands: list[Any], points: np.ndarray, origin: np.ndarray, instructions: list[str], threads: int = 1
) -> list[tuple[Any, float]]:
    """The chosen candidate and its (renormalised) ranking score for each instruction, in step order."""
    return scene_path.choose(artifact, cands, points, origin, instructions, threads)  # NoSegmentDatabaseError: 503


part_frame_inputs = scene_path.part_frame_inputs


def choose_with_alternatives(
    artifact: Any,
    cands: list[Any],
    points: np.ndarray,
    origin: np.ndarray,
    instructions: list[str],
    top: int,
    threads: int = 1,
) -> tuple[list[tuple[Any, float]], list[list[tuple[Any, float]]]]:
    """:func:`choose`'s answer and, per step, the ``top`` best other candidates with their scores, all from one
    ranking pass (:func:`dme.segmentation.scoring.step_probabilities`, which :func:`choose` picks from too)."""
    if artifact.segments is None:
        scene_path.choose(artifact, cands, points, origin, instructions)  # raises NoSegmentDatabaseError
    choices, p = scene_path.choose_with_probabilities(artifact.segments, cands, points, origin, instructions, threads)
    runners_up = []
    for row in p:
        best = int(np.argmax(row))
        runners_up.append(
            [(cands[j], float(row[j])) for j in np.argsort(-row, kind="stable").tolist() if j != best][:top]
        )
    return choices, runners_up
