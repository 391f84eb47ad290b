"""Scene segmentation for the service: candidate segments, ranking against the artifact's training-segment
database and the part-frame inputs of the chosen segment — thin wrappers of :mod:`index_builder.scene_path`
(shared with ``dme evaluate-scenes``); their errors are domain exceptions, answered by :mod:`service.errors`. Runs
on the service's segmentation pool (``DME_SEGMENTATION_WORKERS`` threads, which also caps Open3D's threads: the
pipeline passes that number as ``threads``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from index_builder import scene_path


def candidates(points: np.ndarray, sensor_origin: np.ndarray, artifact: Any = None, threads: int = 1) -> list[Any]:
    return scene_path.segment(points, sensor_origin, threads=threads, artifact=artifact)


def choose(
    artifact: Any, cands: list[Any], points: np.ndarray, origin: np.ndarray, instructions: list[str]
) -> list[tuple[Any, float]]:
    """The chosen candidate and its (renormalised) ranking score for each instruction, in step order."""
    return scene_path.choose(artifact, cands, points, origin, instructions)  # NoSegmentDatabaseError: 503


part_frame_inputs = scene_path.part_frame_inputs


def alternatives(
    artifact: Any, cands: list[Any], points: np.ndarray, origin: np.ndarray, instructions: list[str],
    chosen: list[Any], top: int,
) -> list[list[tuple[Any, float]]]:  # fmt: skip
    """Per step, the ``top`` best-ranked candidates other than the chosen one, with scores on the chosen one's
    scale (ψ⁺ / Σψ⁺ over the step's candidates). A second ranking pass: only computed when a request asks."""
    from dme.language import tokenize
    from dme.segmentation.scoring import rank_candidates

    if artifact.segments is None:
        raise scene_path.NoSegmentDatabaseError("the artifact has no segment database")
    out = []
    for instruction, pick in zip(instructions, chosen, strict=True):
        ranked = rank_candidates(points, cands, tokenize(instruction), artifact.segments, origin)
        total = sum(max(s, 0.0) for _, s in ranked)
        others = [(cands[i], max(s, 0.0) / total if total > 0 else 1.0 / len(ranked)) for i, s in ranked]
        out.append([(c, s) for c, s in others if c is not pick][:top])
    return out
