"""Scene segmentation for the service: candidate segments, ranking against the artifact's training-segment
database and the part-frame inputs of the chosen segment — thin wrappers of :mod:`index_builder.scene_path`
(shared with ``dme evaluate-scenes``) that turn its errors into HTTP answers. Runs on the service's segmentation
pool (``DME_SEGMENTATION_WORKERS`` threads, which also caps Open3D's threads).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from index_builder import scene_path
from service.payloads import RequestError

_THREADS = 1


def configure(threads: int) -> None:
    global _THREADS
    _THREADS = max(1, int(threads))


def candidates(points: np.ndarray, sensor_origin: np.ndarray, artifact: Any = None) -> list[Any]:
    return scene_path.segment(points, sensor_origin, threads=_THREADS, artifact=artifact)


def choose(
    artifact: Any, cands: list[Any], points: np.ndarray, origin: np.ndarray, instructions: list[str]
) -> list[tuple[Any, float]]:
    """The chosen candidate and its (renormalised) ranking score for each instruction, in step order."""
    try:
        return scene_path.choose(artifact, cands, points, origin, instructions)
    except scene_path.NoSegmentDatabaseError as exc:
        raise RequestError(503, str(exc)) from None


part_frame_inputs = scene_path.part_frame_inputs
