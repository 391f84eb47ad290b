"""Scene segmentation for the service: candidate segments, ranking against the artifact's training segments,
and the part-frame inputs of a chosen segment. Delegates to :mod:`dme.segmentation`."""

from __future__ import annotations

from typing import Any

import numpy as np


def candidates(points: np.ndarray, sensor_origin: np.ndarray) -> list[Any]:
    raise NotImplementedError


def choose(artifact: Any, cands: list[Any], points: np.ndarray, origin: np.ndarray, instructions: list[str]) -> list:
    raise NotImplementedError


def part_frame_inputs(cand: Any, points: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    raise NotImplementedError
