"""Size of a segment and the size similarity of the ranking: a drawer front is not a button, whatever its grid.

The ranking's occupancy grids cover a hand-sized cube around the part (``dme.grids``): a 40 cm door and a 20 cm
housing both fill it, and a large candidate's grid says little about its size. The principal extents (the sides
of the principal-axes bounding box, largest first) do; the similarity of a candidate to a training segment is
``exp(−‖log e_c − log e_s‖² / (2σ²))`` over the three extents (floored at ``MIN_EXTENT_M``, so flat faces compare
by their outline).

The shape similarity leaves size out: it compares the ratios of the two smaller extents to the largest,
``exp(−‖log r_c − log r_s‖² / (2σ²))`` with r = (e₂/e₁, e₃/e₁), so a knob as deep as it is wide matches a
training knob of another size and not a thin sliver of a face.

    from dme.segmentation.size import principal_extents, shape_similarity, size_similarity
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

MIN_EXTENT_M = 0.01


def principal_extents(points: np.ndarray) -> np.ndarray:
    """(3,) sides of the principal-axes bounding box of ``points`` (m), largest first; zeros for < 2 points."""
    p = np.asarray(points, np.float64)
    if len(p) < 2:
        return np.zeros(3)
    c = p - p.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    proj = c @ vt.T
    ext = np.zeros(3)
    ext[: proj.shape[1]] = proj.max(axis=0) - proj.min(axis=0)
    return np.sort(ext)[::-1]


def extents_of(point_sets: Sequence[np.ndarray]) -> np.ndarray:
    """(n, 3) :func:`principal_extents` of each point set."""
    return np.stack([principal_extents(p) for p in point_sets]) if len(point_sets) else np.zeros((0, 3))


def size_similarity(candidate: np.ndarray, segments: np.ndarray, sigma: float) -> np.ndarray:
    """(C, S) similarity in (0, 1] of candidate extents (C, 3) to segment extents (S, 3); σ in log units."""
    a = np.log(np.maximum(np.asarray(candidate, np.float64), MIN_EXTENT_M))
    b = np.log(np.maximum(np.asarray(segments, np.float64), MIN_EXTENT_M))
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    return np.exp(-d2 / (2.0 * sigma**2))


def _log_ratios(extents: np.ndarray) -> np.ndarray:
    e = np.log(np.maximum(np.asarray(extents, np.float64).reshape(-1, 3), MIN_EXTENT_M))
    return e[:, 1:] - e[:, :1]


def shape_similarity(candidate: np.ndarray, segments: np.ndarray, sigma: float) -> np.ndarray:
    """(C, S) similarity in (0, 1] of the candidates' shapes (extents (C, 3), largest first) to the segments'
    (S, 3): the extent ratios e₂/e₁ and e₃/e₁ compared in log units (σ); the same at any scale."""
    a = _log_ratios(candidate)
    b = _log_ratios(segments)
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    return np.exp(-d2 / (2.0 * sigma**2))
