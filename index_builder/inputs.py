"""The one place that turns a part point cloud and instruction tokens into the network's inputs.

The builder (recall queries) and the service (every request) both call :func:`part_inputs`, so offline and
online inputs cannot drift apart. It delegates to the checkpoint's own ``LoadedModel.pair_inputs`` (grids and
bag of words exactly as the model was trained).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def part_inputs(
    model: Any,
    part_points: np.ndarray,
    tokens: Sequence[str],
    scene_points: np.ndarray | None = None,
    sensor_origin: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(pc (D_p,), bow (|V|,)) float32 for one part (points in its part frame; scene points and sensor origin,
    when given, also in the part frame)."""
    pc, bow = model.pair_inputs(
        points=part_points, tokens=list(tokens), scene_points=scene_points, sensor_origin=sensor_origin
    )
    return np.asarray(pc, np.float32).reshape(-1), np.asarray(bow, np.float32).reshape(-1)


def trajectory_embeddings(model: Any, vectors: np.ndarray) -> np.ndarray:
    """Φ_T of raw (B,150) encodings: the checkpoint's own input normalisation, then the trajectory branch."""
    return np.asarray(model.embed_trajectories(model.trajectory_inputs(vectors)), np.float32)
