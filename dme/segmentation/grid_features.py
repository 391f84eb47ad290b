"""Occupancy grids of segments for ranking: the paper's 100³ grid averaged to 50³, stored sparse and L2-normalised.

    from dme.segmentation.grid_features import candidate_grids, segment_grid, sparse_grids
    g = sparse_grids([segment_grid(part_points)])        # (1, 50³) CSR, unit rows
    cosines = (candidate_grids(candidates) @ g.T).toarray()

The full 100³ grid of the paper (``dme.grids.full_grid`` of the part alone, no context cells: candidates and
training segments are compared on their own shape), averaged over 2×2×2 blocks to 50³ (0.5 cm) — the grid is
smooth at that scale (spread kernel exp(−d/1 cell)); cosines of similar shapes stay close to the 100³ grid's
(``tests/segmentation/test_ranking.py`` bounds the difference), at 1/8 of the memory — stored sparse (CSR, values
< 1e-3 of the maximum dropped, float16 on disk), rows L2-normalised, so all cosines are one sparse matrix product.

Run the tests: ``pytest tests/segmentation/test_ranking.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy import ndimage, sparse

from dme.grids_reference import CELL_M, HALF_EXTENT_M, N_CELLS, GridConfig, spread_kernel_1d

GRID_BLOCK = 2
GRID_SIDE = N_CELLS // GRID_BLOCK  # 50
GRID_DIM = GRID_SIDE**3
SPARSE_MIN = 1e-3
_GRID_CONFIG = GridConfig()


def segment_grid(part_points: np.ndarray, config: GridConfig = _GRID_CONFIG) -> np.ndarray:
    """(50,50,50) float32: ``dme.grids.full_grid(part_points)`` averaged over 2×2×2 blocks, computed on the
    occupied sub-box only (the same values, ~30× faster for a hand-sized part)."""
    p = np.asarray(part_points, np.float64).reshape(-1, 3)
    ijk = np.floor((p + HALF_EXTENT_M) / CELL_M).astype(np.int64)
    ijk = ijk[np.all((ijk >= 0) & (ijk < N_CELLS), axis=1)]
    out = np.zeros((GRID_SIDE,) * 3, np.float32)
    if ijk.size == 0:
        return out
    r = config.spread_radius_cells
    lo = np.maximum(ijk.min(axis=0) - r, 0)
    hi = np.minimum(ijk.max(axis=0) + r + 1, N_CELLS)
    lo -= lo % GRID_BLOCK
    hi += (-hi) % GRID_BLOCK
    shape = hi - lo
    local = ijk - lo
    flat = (local[:, 0] * shape[1] + local[:, 1]) * shape[2] + local[:, 2]
    sub = np.bincount(flat, minlength=int(np.prod(shape))).reshape(shape).astype(np.float32)
    k = spread_kernel_1d(config)
    for axis in range(3):
        sub = ndimage.convolve1d(sub, k, axis=axis, mode="constant", cval=0.0)
    sub /= float(sub.max())
    b = GRID_BLOCK
    n = shape // b
    blocks = sub.reshape(n[0], b, n[1], b, n[2], b).mean(axis=(1, 3, 5))
    lb = lo // b
    out[lb[0] : lb[0] + n[0], lb[1] : lb[1] + n[1], lb[2] : lb[2] + n[2]] = blocks
    return out


def sparse_grids(grids: Sequence[np.ndarray]) -> sparse.csr_matrix:
    """Stack grids into a CSR matrix (n, 50³) with small values dropped and L2-normalised rows."""
    rows = []
    for g in grids:
        v = np.asarray(g, np.float32).reshape(-1)
        m = float(v.max()) if v.size else 0.0
        idx = np.flatnonzero(v > SPARSE_MIN * m) if m > 0 else np.zeros(0, np.int64)
        vals = v[idx]
        norm = float(np.linalg.norm(vals))
        rows.append((idx, vals / norm if norm > 0 else vals))
    indptr = np.zeros(len(rows) + 1, np.int64)
    indptr[1:] = np.cumsum([len(i) for i, _ in rows])
    indices = np.concatenate([i for i, _ in rows]).astype(np.int32) if rows else np.zeros(0, np.int32)
    data = np.concatenate([v for _, v in rows]).astype(np.float32) if rows else np.zeros(0, np.float32)
    return sparse.csr_matrix((data, indices, indptr), shape=(len(rows), GRID_DIM))


def candidate_grids(
    candidates: Sequence[object], threads: int = 1, rows: np.ndarray | None = None
) -> sparse.csr_matrix:
    """Sparse grids of candidates (objects with ``part_points()``, e.g. :class:`~.candidates.Candidate`);
    ``threads`` > 1 computes them on that many threads (the convolutions release the GIL: ~1.8× on 2 cores);
    ``rows``: compute only these candidates' grids, the other rows stay empty (cosine 0 with everything)."""
    todo = np.arange(len(candidates)) if rows is None else np.asarray(rows, np.int64)
    clouds = [candidates[int(i)].part_points() for i in todo]  # type: ignore[attr-defined]
    if threads > 1 and len(clouds) > 1:
        with ThreadPoolExecutor(min(threads, len(clouds)), thread_name_prefix="dme-grids") as pool:
            g = sparse_grids(list(pool.map(segment_grid, clouds)))
    else:
        g = sparse_grids([segment_grid(p) for p in clouds])
    if rows is None:
        return g
    place = sparse.csr_matrix(
        (np.ones(len(todo), np.float32), (todo, np.arange(len(todo)))), (len(candidates), len(todo))
    )
    return (place @ g).tocsr()
