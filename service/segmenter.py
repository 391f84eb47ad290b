"""Scene segmentation for the service: candidate segments (:mod:`dme.segmentation.candidates`), ranking against
the artifact's training-segment database (:mod:`dme.segmentation.ranking`), and the part-frame inputs of the
chosen segment. Runs on the service's segmentation pool (``DME_SEGMENTATION_WORKERS`` threads, which also caps
Open3D's threads).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from dme.language import tokenize
from service.payloads import RequestError

_THREADS = 1


def configure(threads: int) -> None:
    global _THREADS
    _THREADS = max(1, int(threads))


def candidates(points: np.ndarray, sensor_origin: np.ndarray) -> list[Any]:
    from dme.segmentation.candidates import SegmentationConfig, generate_candidates

    cfg = replace(SegmentationConfig(), threads=_THREADS, max_points=max(len(points), 1))
    return generate_candidates(points, sensor_origin=sensor_origin, config=cfg).candidates


def choose(
    artifact: Any, cands: list[Any], points: np.ndarray, origin: np.ndarray, instructions: list[str]
) -> list[tuple[Any, float]]:
    """The chosen candidate and its (renormalised) ranking score for each instruction, in step order."""
    db = artifact.segments
    if db is None:
        raise RequestError(
            503,
            f"artifact {artifact.version} has no segment database, so scenes cannot be segmented; "
            "send a pre-segmented part to /v1/infer/part or rebuild the artifact with segments",
        )
    from dme.segmentation.ranking import choose_parts_for_manual

    picks = choose_parts_for_manual(points, cands, [tokenize(t) for t in instructions], db, origin)
    return [(cands[i], float(s)) for i, s in picks]


def part_frame_inputs(cand: Any, points: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(part points, the other scene points, the sensor origin), all in the candidate's part frame."""
    T = np.asarray(cand.frame, np.float64)
    R, t = T[:3, :3], T[:3, 3]
    keep = np.ones(len(points), bool)
    keep[cand.indices] = False
    others = ((points[keep].astype(np.float64) - t) @ R).astype(np.float32)
    origin_part = ((np.asarray(origin, np.float64) - t) @ R).astype(np.float32)
    return cand.part_points(), others, origin_part
