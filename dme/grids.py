"""Occupancy grids of a part point cloud, the fast path (docs/method.md §3 "Occupancy grid"): the compact grids
computed sparsely with numba kernels, bit-identical to the dense reference of :mod:`dme.grids_reference`.

    from dme.grids import compact_grids, coarse_grid
    x = compact_grids(part_points, scene_points, sensor_origin)   # (2000,) float32, the network's input
    g = coarse_grid(part_points)                                   # (10,10,10) the real pack's layout

* :func:`compact_grids` — the network's 2000-d point-cloud input (:func:`~dme.grids_reference.compact_from_full`
  of :func:`~dme.grids_reference.full_grid`), touching only the part's neighbourhood, its context cells and the
  ray-traced cells (an octree over the z-buffer, a numba kernel for the rays); bit-identical to
  :func:`~dme.grids_reference.compact_grids_reference`. The per-cell ray test reproduces numpy's float32
  ``rel @ basis`` as OpenBLAS's sgemm computes it (fused multiply-adds); ``tests/test_grids_sparse.py`` checks that
  on the machine it runs on.
* :func:`coarse_grid` — the 10³ block average of the full grid (its first 1000 values).

The reference's names (``full_grid``, ``GridConfig``, the constants, ...) are importable from here too. All points
are in the **part frame** (:func:`~dme.grids_reference.to_part_frame`). Benchmark:
``python benchmarks/bench_grids.py``; tests: ``pytest tests/test_grids.py tests/test_grids_sparse.py``.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from dme.grids_reference import (
    CELL_M,
    COARSE,
    HALF_EXTENT_M,
    N_CELLS,
    GridConfig,
    Rays,
    block_average,
    cell_indices,
    coarse_from_full,
    compact_from_full,
    compact_grids_reference,
    fine_from_full,
    full_grid,
    point_counts,
    sensor_rays,
    spread,
    spread_kernel_1d,
    to_part_frame,
)

__all__ = [
    "CELL_M",
    "COARSE",
    "HALF_EXTENT_M",
    "N_CELLS",
    "GridConfig",
    "block_average",
    "coarse_from_full",
    "coarse_grid",
    "compact_from_full",
    "compact_grids",
    "compact_grids_reference",
    "fine_from_full",
    "full_grid",
    "point_counts",
    "spread",
    "spread_kernel_1d",
    "to_part_frame",
]

_DEFAULT_CONFIG = GridConfig()  # frozen: one shared default


def coarse_grid(points: np.ndarray, config: GridConfig = _DEFAULT_CONFIG) -> np.ndarray:
    """(10,10,10) float32: the 10³ block average of :func:`full_grid` of the part's points (part frame), computed
    sparsely (:func:`compact_grids`)."""
    return compact_grids(points, config=config)[: COARSE**3].reshape(COARSE, COARSE, COARSE)


def compact_grids(
    part_points: np.ndarray,
    scene_points: np.ndarray | None = None,
    sensor_origin: np.ndarray | None = None,
    config: GridConfig = _DEFAULT_CONFIG,
) -> np.ndarray:
    """(2000,) float32: the network's point-cloud input (see :func:`compact_from_full`), computed sparsely (see
    "sparse formulation" below) without the 100³ cube; equal to :func:`compact_grids_reference` (bit-identical in
    ``tests/test_grids_sparse.py``)."""
    return _compact_sparse(part_points, scene_points, sensor_origin, config)


# ---- sparse formulation -------------------------------------------------------------------------------------
#
# The compact grids are block sums of the full grid, and the full grid is zero except (a) the spread part cells
# (the occupied cells' bounding box grown by the kernel radius), (b) scene-only cells within the context distance
# of a part cell, (c) ray-traced hollow cells (value ``context_value`` where they hold no part point). (a) and (b)
# lie in the part's bounding box grown by max(spread radius, context distance): the box ``E``, computed cell by
# cell with the dense code's arithmetic. (c) outside ``E`` contributes ``context_value`` per cell, so only the
# number of hollow cells per block is needed: an octree over the cube classifies boxes of cells as all / none /
# mixed hollow from bounds on their rays' bins and depths (conservatively, so float rounding cannot misclassify),
# and only the cells of mixed boxes at the finest level are projected one by one.

_CENTERS = (np.arange(N_CELLS, dtype=np.float32) + 0.5) * CELL_M - HALF_EXTENT_M  # as in hollow_behind
_FINE_LO = (N_CELLS - 4 * COARSE) // 2  # first cell of the central 40³ cube
_EPS_DEPTH_M = 1e-5  # float32 depth rounding is ~1e-7 m: bounds this far from a test's threshold decide it
_OCTREE_TOP = 16  # cells per side of the octree's top-level boxes
_OCTREE_LEAF = 16  # mixed boxes of at most this many cells per side are resolved cell by cell (numba)


def _block_edges() -> tuple[np.ndarray, np.ndarray]:
    """First cells (10,) per axis of the coarse (2.5 cm) and of the fine (central 1 cm) blocks."""
    return np.arange(COARSE) * (N_CELLS // COARSE), np.arange(COARSE) * 4 + _FINE_LO


def _box_block_counts(lo: np.ndarray, hi: np.ndarray, fine: bool) -> np.ndarray:
    """(10,10,10) float64: number of cells of the boxes [lo, hi) (n,3) in each coarse (or fine) block."""
    if not len(lo):
        return np.zeros((COARSE,) * 3)
    starts = _block_edges()[1 if fine else 0]
    size = 4 if fine else N_CELLS // COARSE
    ov = np.clip(np.minimum(hi[:, :, None], starts + size) - np.maximum(lo[:, :, None], starts), 0, None)
    ov = ov.astype(np.float64)  # (n, 3, 10)
    yz = (ov[:, 1, :, None] * ov[:, 2, None, :]).reshape(len(lo), COARSE * COARSE)
    return (ov[:, 0].T @ yz).reshape((COARSE,) * 3)


@numba.njit(cache=True, nogil=True)
def _correlate_rows(a, w, out, acc):  # type: ignore[no-untyped-def]
    """``out[t] = float32(a[t]·w[r] + Σ_{j=r..1} (a[t−j] + a[t+j])·w[r−j])`` over the rows ``t`` of the 2-D float32
    ``a`` (zero outside), in float64: scipy.ndimage's ``correlate1d`` arithmetic for a symmetric odd kernel, in
    its order, but vectorised across each row (``acc``: a float64 scratch row)."""
    r = (len(w) - 1) // 2
    n, m = a.shape
    for t in range(n):
        for i in range(m):
            acc[i] = np.float64(a[t, i]) * w[r]
        for j in range(r, 0, -1):
            wj = w[r - j]
            lo, hi = t - j, t + j
            if lo >= 0 and hi < n:
                for i in range(m):
                    acc[i] += (np.float64(a[lo, i]) + np.float64(a[hi, i])) * wj
            elif lo >= 0:  # the other tap is padding: x + 0.0 == x for the non-negative values here
                for i in range(m):
                    acc[i] += np.float64(a[lo, i]) * wj
            elif hi < n:
                for i in range(m):
                    acc[i] += np.float64(a[hi, i]) * wj
        for i in range(m):
            out[t, i] = np.float32(acc[i])


@numba.njit(cache=True, nogil=True)
def _spread_box(sub, k):  # type: ignore[no-untyped-def]
    """The three ``ndimage.convolve1d(sub, k, axis, mode="constant")`` passes of :func:`spread` on a box of
    non-negative float32 counts, bit-identical (``tests/test_grids_sparse.py``), ≈ 3× faster on a part's box."""
    w = k.astype(np.float64)
    n0, n1, n2 = sub.shape
    a = np.ascontiguousarray(sub)
    b = np.empty_like(a)
    acc = np.empty(max(n1 * n2, n0 * n1, 1))
    _correlate_rows(a.reshape(n0, n1 * n2), w, b.reshape(n0, n1 * n2), acc)
    for x in range(n0):
        _correlate_rows(b[x], w, a[x], acc)
    t = np.ascontiguousarray(a.transpose(2, 0, 1)).reshape(n2, n0 * n1)
    u = np.empty_like(t)
    _correlate_rows(t, w, u, acc)
    return np.ascontiguousarray(u.reshape(n2, n0, n1).transpose(1, 2, 0))


@numba.njit(cache=True, nogil=True)
def _block_sums(grid, lo, fine_lo):  # type: ignore[no-untyped-def]
    """(coarse, fine) (10,10,10) float64 sums of the cells of ``grid`` (a box of cells starting at cell ``lo``)
    per coarse block (10 cells a side) and per fine block (4 cells a side, the central 40³ from ``fine_lo``)."""
    coarse = np.zeros((10, 10, 10))
    fine = np.zeros((10, 10, 10))
    nx, ny, nz = grid.shape
    cz = np.empty(nz, np.int64)
    fz = np.empty(nz, np.int64)
    for z in range(nz):
        cz[z] = (lo[2] + z) // 10
        fz[z] = (lo[2] + z - fine_lo) // 4 if 0 <= lo[2] + z - fine_lo < 40 else -1
    for x in range(nx):
        cx = (lo[0] + x) // 10
        fx = (lo[0] + x - fine_lo) // 4 if 0 <= lo[0] + x - fine_lo < 40 else -1
        for y in range(ny):
            cy = (lo[1] + y) // 10
            fy = (lo[1] + y - fine_lo) // 4 if 0 <= lo[1] + y - fine_lo < 40 else -1
            for z in range(nz):
                v = np.float64(grid[x, y, z])
                if v != 0.0:
                    coarse[cx, cy, cz[z]] += v
                    if fx >= 0 and fy >= 0 and fz[z] >= 0:
                        fine[fx, fy, fz[z]] += v
    return coarse, fine


@numba.njit(cache=True, nogil=True)
def _fma32(a: float, b: float, c: float) -> float:
    """float32 ``a·b + c`` rounded once, as OpenBLAS's sgemm kernel computes the dense code's ``rel @ basis``."""
    return np.float32(np.float64(a) * np.float64(b) + np.float64(c))


@numba.njit(cache=True, nogil=True)
def _project_one(x, y, z, o, basis, bin_size):  # type: ignore[no-untyped-def]
    """:meth:`~dme.grids_reference.Rays.project` of one point, with the same float32 operations (bit-identical: see
    the tests)."""
    d0, d1, d2 = np.float32(x - o[0]), np.float32(y - o[1]), np.float32(z - o[2])
    r0 = _fma32(d2, basis[2, 0], _fma32(d1, basis[1, 0], np.float32(d0 * basis[0, 0])))
    r1 = _fma32(d2, basis[2, 1], _fma32(d1, basis[1, 1], np.float32(d0 * basis[0, 1])))
    r2 = _fma32(d2, basis[2, 2], _fma32(d1, basis[1, 2], np.float32(d0 * basis[0, 2])))
    front = r0 > np.float32(1e-6)
    zz = r0 if front else np.float32(1.0)
    u = int(np.floor(np.float32(np.float32(r1 / zz) / bin_size)))
    v = int(np.floor(np.float32(np.float32(r2 / zz) / bin_size)))
    depth = np.float32(np.sqrt(np.float32(np.float32(np.float32(r0 * r0) + np.float32(r1 * r1)) + np.float32(r2 * r2))))
    return u, v, depth, front


@numba.njit(cache=True, nogil=True)
def _zbuffer_kernel(points, o, basis, bin_size, lo0, lo1, zbuf):  # type: ignore[no-untyped-def]
    """Per bin of ``zbuf`` (bins from (lo0, lo1)) the smallest depth of the points in front of the sensor."""
    for n in range(points.shape[0]):
        u, v, depth, front = _project_one(points[n, 0], points[n, 1], points[n, 2], o, basis, bin_size)
        a, b = u - lo0, v - lo1
        if front and 0 <= a < zbuf.shape[0] and 0 <= b < zbuf.shape[1] and depth < zbuf[a, b]:
            zbuf[a, b] = depth


@numba.njit(cache=True, nogil=True)
def _hollow_kernel(  # type: ignore[no-untyped-def]
    box_lo, box_hi, centers, o, basis, bin_size, zbuf, lo0, lo1, cell, fill, e_lo, e_hi, hollow_e, coarse, fine
):
    """Test every cell of the boxes [box_lo, box_hi) like :func:`~dme.grids_reference.hollow_behind`; a hollow cell
    inside the box [e_lo, e_hi) is set in ``hollow_e``, one outside it is counted in its coarse and fine block."""
    for n in range(box_lo.shape[0]):
        for i in range(box_lo[n, 0], box_hi[n, 0]):
            for j in range(box_lo[n, 1], box_hi[n, 1]):
                for k in range(box_lo[n, 2], box_hi[n, 2]):
                    u, v, depth, front = _project_one(centers[i], centers[j], centers[k], o, basis, bin_size)
                    a, b = u - lo0, v - lo1
                    if not (front and 0 <= a < zbuf.shape[0] and 0 <= b < zbuf.shape[1]):
                        continue
                    s = zbuf[a, b]
                    if not (depth > np.float32(s + cell) and depth <= np.float32(s + fill)):
                        continue
                    if e_lo[0] <= i < e_hi[0] and e_lo[1] <= j < e_hi[1] and e_lo[2] <= k < e_hi[2]:
                        hollow_e[i - e_lo[0], j - e_lo[1], k - e_lo[2]] = True
                        continue
                    coarse[i // 10, j // 10, k // 10] += 1.0
                    fi, fj, fk = i - 30, j - 30, k - 30
                    if 0 <= fi < 40 and 0 <= fj < 40 and 0 <= fk < 40:
                        fine[fi // 4, fj // 4, fk // 4] += 1.0


class _ZBuffer:
    """Per-bin nearest scene depth over a bin range covering every cell, with range queries for the octree:
    occupancy counts (summed-area table) and the min / max surface depth over a rectangle of bins (2-D sparse
    tables)."""

    def __init__(self, rays: Rays, scene: np.ndarray) -> None:
        self.rays = rays
        self.o32 = rays.origin.astype(np.float32)
        self.bin32 = np.float32(rays.bin_size)
        c = np.array([_CENTERS[0], _CENTERS[-1]], np.float64)
        corners = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3)
        u, v, _ = self._project64(corners)
        self.lo = np.array([np.floor(u.min()) - 2, np.floor(v.min()) - 2], np.int64)
        hi = np.array([np.floor(u.max()) + 3, np.floor(v.max()) + 3], np.int64)
        self.shape = (int(hi[0] - self.lo[0]), int(hi[1] - self.lo[1]))
        self.zbuf = np.full(self.shape, np.inf, np.float32)
        pts = np.ascontiguousarray(scene, np.float32)
        _zbuffer_kernel(pts, self.o32, rays.basis, self.bin32, int(self.lo[0]), int(self.lo[1]), self.zbuf)
        occ = np.isfinite(self.zbuf)
        self.sat = np.zeros((self.shape[0] + 1, self.shape[1] + 1), np.int64)
        self.sat[1:, 1:] = occ.cumsum(0).cumsum(1)
        self.any = bool(occ.any())
        # a 2-D sparse table: mins[p, q, a, b] = min over bins [a, a + 2^p) × [b, b + 2^q) (beyond: empty)
        lv = [max(1, int(np.ceil(np.log2(s))) + 1) for s in self.shape]
        self.mins = self._sparse_table(self.zbuf.astype(np.float64), lv, np.minimum)
        self.maxs = self._sparse_table(np.where(occ, self.zbuf, -np.inf).astype(np.float64), lv, np.maximum)

    @staticmethod
    def _sparse_table(x: np.ndarray, levels: list[int], op: np.ufunc) -> np.ndarray:
        out = np.empty((levels[0], levels[1], *x.shape))
        out[0, 0] = x
        for p in range(1, levels[0]):
            h = 1 << (p - 1)
            out[p, 0] = out[p - 1, 0]
            if h < x.shape[0]:
                op(out[p - 1, 0, :-h], out[p - 1, 0, h:], out=out[p, 0, :-h])
        for q in range(1, levels[1]):
            h = 1 << (q - 1)
            out[:, q] = out[:, q - 1]
            if h < x.shape[1]:
                op(out[:, q - 1, :, :-h], out[:, q - 1, :, h:], out=out[:, q, :, :-h])
        return out

    def _range(self, table: np.ndarray, op: np.ufunc, a0, a1, b0, b1) -> np.ndarray:  # type: ignore[no-untyped-def]
        """op over bins [a0, a1) × [b0, b1) (non-empty, inside the range) from four overlapping windows."""
        p = np.floor(np.log2(a1 - a0)).astype(np.int64)
        q = np.floor(np.log2(b1 - b0)).astype(np.int64)
        a2, b2 = a1 - (1 << p), b1 - (1 << q)
        return op(op(table[p, q, a0, b0], table[p, q, a2, b0]), op(table[p, q, a0, b2], table[p, q, a2, b2]))

    def _project64(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rel = (p - self.rays.origin) @ self.rays.basis.astype(np.float64)
        return rel[..., 1] / rel[..., 0] / self.rays.bin_size, rel[..., 2] / rel[..., 0] / self.rays.bin_size, rel

    def classify(self, lo: np.ndarray, hi: np.ndarray, config: GridConfig) -> tuple[np.ndarray, np.ndarray]:
        """(all hollow, none hollow) bool (n,) of the boxes of cells [lo, hi) (n,3); neither = mixed."""
        c_lo = _CENTERS[lo].astype(np.float64)
        c_hi = _CENTERS[hi - 1].astype(np.float64)
        sel = np.array([[(m >> a) & 1 for a in range(3)] for m in range(8)], bool)  # (8,3) corner choice
        corners = np.where(sel[None], c_hi[:, None], c_lo[:, None])  # (n,8,3)
        u, v, rel = self._project64(corners)
        d = np.linalg.norm(rel, axis=2)
        d_max = d.max(1) + _EPS_DEPTH_M
        o = self.rays.origin
        d_min = np.linalg.norm(np.clip(o, c_lo, c_hi) - o, axis=1) - _EPS_DEPTH_M
        # the bins of the cell centres inside the box: float32 rounding moves a centre by < 1e-4 bins
        u0 = np.floor(u.min(1) - 1e-3).astype(np.int64) - self.lo[0]
        u1 = np.floor(u.max(1) + 1e-3).astype(np.int64) + 1 - self.lo[0]
        v0 = np.floor(v.min(1) - 1e-3).astype(np.int64) - self.lo[1]
        v1 = np.floor(v.max(1) + 1e-3).astype(np.int64) + 1 - self.lo[1]
        area = (u1 - u0) * (v1 - v0)
        a0, a1 = np.clip(u0, 0, self.shape[0] - 1), np.clip(u1, 1, self.shape[0])
        b0, b1 = np.clip(v0, 0, self.shape[1] - 1), np.clip(v1, 1, self.shape[1])
        a1, b1 = np.maximum(a1, a0 + 1), np.maximum(b1, b0 + 1)
        s = self.sat
        occ = s[a1, b1] - s[a0, b1] - s[a1, b0] + s[a0, b0]
        s_min = self._range(self.mins, np.minimum, a0, a1, b0, b1)
        s_max = self._range(self.maxs, np.maximum, a0, a1, b0, b1)
        cell, fill = np.float64(CELL_M), np.float64(config.fill_depth_m)
        inside = (u0 >= 0) & (v0 >= 0) & (u1 <= self.shape[0]) & (v1 <= self.shape[1])
        all_ = inside & (occ == area) & (s_max + cell < d_min) & (s_min + fill >= d_max)
        none = (occ == 0) | (inside & ((s_min + cell >= d_max) | (s_max + fill < d_min)))
        return all_, none & ~all_

    def hollow_cells(
        self, box_lo: np.ndarray, box_hi: np.ndarray, config: GridConfig, e_lo: np.ndarray, e_hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(hollow mask of the box [e_lo, e_hi), coarse counts, fine counts of the hollow cells outside it) of
        the cells of the boxes [box_lo, box_hi), each tested like :func:`~dme.grids_reference.hollow_behind` (numba
        kernel)."""
        hollow_e = np.zeros(tuple(np.maximum(e_hi - e_lo, 0)), bool)
        coarse, fine = np.zeros((COARSE,) * 3), np.zeros((COARSE,) * 3)
        _hollow_kernel(
            np.ascontiguousarray(box_lo, np.int64),
            np.ascontiguousarray(box_hi, np.int64),
            _CENTERS,
            self.o32,
            self.rays.basis,
            self.bin32,
            self.zbuf,
            int(self.lo[0]),
            int(self.lo[1]),
            np.float32(CELL_M),
            np.float32(config.fill_depth_m),
            np.asarray(e_lo, np.int64),
            np.asarray(e_hi, np.int64),
            hollow_e,
            coarse,
            fine,
        )
        return hollow_e, coarse, fine


def _octree_hollow(zb: _ZBuffer, config: GridConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lo, hi) (a,3) of boxes whose cells are all hollow and (lo, hi) (m,3) of the mixed leaf boxes."""
    starts = np.arange(0, N_CELLS, _OCTREE_TOP)
    lo = np.stack(np.meshgrid(starts, starts, starts, indexing="ij"), -1).reshape(-1, 3)
    hi = np.minimum(lo + _OCTREE_TOP, N_CELLS)
    out: dict[str, list[np.ndarray]] = {"all_lo": [], "all_hi": [], "mix_lo": [], "mix_hi": []}
    sel = np.array([[(m >> a) & 1 for a in range(3)] for m in range(8)], np.int64)
    while len(lo):
        is_all, is_none = zb.classify(lo, hi, config)
        out["all_lo"].append(lo[is_all])
        out["all_hi"].append(hi[is_all])
        mixed = ~(is_all | is_none)
        lo, hi = lo[mixed], hi[mixed]
        leaf = np.max(hi - lo, axis=1) <= _OCTREE_LEAF
        out["mix_lo"].append(lo[leaf])
        out["mix_hi"].append(hi[leaf])
        lo, hi = lo[~leaf], hi[~leaf]
        mid = (lo + hi + 1) // 2
        child_lo = np.where(sel[None] == 0, lo[:, None], mid[:, None]).reshape(-1, 3)
        child_hi = np.where(sel[None] == 0, mid[:, None], hi[:, None]).reshape(-1, 3)
        keep = np.all(child_hi > child_lo, axis=1)
        lo, hi = child_lo[keep], child_hi[keep]
    cat = {key: np.concatenate(v) if v else np.zeros((0, 3), np.int64) for key, v in out.items()}
    return cat["all_lo"], cat["all_hi"], cat["mix_lo"], cat["mix_hi"]


def _paint_boxes(shape: tuple[int, ...], lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """bool array of ``shape``: the union of boxes [lo, hi) (n,3), via a 3-D difference array."""
    d = np.zeros(tuple(s + 1 for s in shape), np.int32)
    for m in range(8):
        sel = [(m >> a) & 1 for a in range(3)]
        idx = tuple(np.where(sel[a], hi[:, a], lo[:, a]) for a in range(3))
        np.add.at(d, idx, (-1) ** sum(sel))
    return d.cumsum(0).cumsum(1).cumsum(2)[: shape[0], : shape[1], : shape[2]] > 0


def _compact_sparse(
    part_points: np.ndarray,
    scene_points: np.ndarray | None,
    sensor_origin: np.ndarray | None,
    config: GridConfig,
) -> np.ndarray:
    """:func:`compact_grids` touching only the cells that can be non-zero (see the comment above)."""
    n = N_CELLS
    flat = np.unique(cell_indices(part_points), return_counts=True)
    cells, counts = flat
    ijk = np.stack(np.unravel_index(cells, (n, n, n)), 1)
    scene = None
    if scene_points is not None and len(scene_points):
        scene = np.asarray(scene_points, np.float32).reshape(-1, 3)
        margin = HALF_EXTENT_M + config.fill_depth_m if sensor_origin is not None else HALF_EXTENT_M
        a = np.abs(scene)
        scene = scene[(a[:, 0] < margin) & (a[:, 1] < margin) & (a[:, 2] < margin)]
    r_spread = config.spread_radius_cells
    r_ctx = max(0, round(config.context_distance_m / CELL_M))
    sums = [np.zeros((COARSE,) * 3), np.zeros((COARSE,) * 3)]  # coarse, fine block sums
    e_lo = e_hi = None
    if len(cells):
        # the part's spread values, on the same sub-box (same taps, same order) as :func:`spread`
        s_lo = np.maximum(ijk.min(0) - r_spread, 0)
        s_hi = np.minimum(ijk.max(0) + r_spread + 1, n)
        sub = np.zeros(tuple(s_hi - s_lo), np.float32)
        sub[tuple((ijk - s_lo).T)] = counts.astype(np.float32)
        sub = _spread_box(sub, spread_kernel_1d(config))
        m = float(sub.max())
        if m > 0:
            sub /= m
        r_e = max(r_spread, r_ctx) if scene is not None else r_spread
        e_lo = np.maximum(ijk.min(0) - r_e, 0)
        e_hi = np.minimum(ijk.max(0) + r_e + 1, n)
        grid = np.zeros(tuple(e_hi - e_lo), np.float32)
        off = s_lo - e_lo
        grid[off[0] : off[0] + sub.shape[0], off[1] : off[1] + sub.shape[1], off[2] : off[2] + sub.shape[2]] = sub
        part = np.zeros(grid.shape, bool)
        part[tuple((ijk - e_lo).T)] = True
        if scene is not None:
            near = ndimage.maximum_filter(part, size=2 * r_ctx + 1, mode="constant") if r_ctx else part
            s_ijk = np.stack(np.unravel_index(cell_indices(scene), (n, n, n)), 1) - e_lo
            s_ijk = s_ijk[np.all((s_ijk >= 0) & (s_ijk < grid.shape), axis=1)]
            context = np.zeros(grid.shape, bool)
            context[tuple(s_ijk.T)] = True
            context &= near
    hollow_outside = [np.zeros((COARSE,) * 3), np.zeros((COARSE,) * 3)]
    hollow_e = None
    if scene is not None and sensor_origin is not None and len(scene):
        rays = sensor_rays(np.asarray(sensor_origin))
        zb = _ZBuffer(rays, scene) if rays is not None else None
        if zb is not None and zb.any:
            a_lo, a_hi, m_lo, m_hi = _octree_hollow(zb, config)
            ee_lo = e_lo if e_lo is not None else np.zeros(3, np.int64)
            ee_hi = e_hi if e_hi is not None else np.zeros(3, np.int64)
            hollow_e, c_out, f_out = zb.hollow_cells(m_lo, m_hi, config, ee_lo, ee_hi)
            hollow_outside[0] += c_out + _box_block_counts(a_lo, a_hi, False)
            hollow_outside[1] += f_out + _box_block_counts(a_lo, a_hi, True)
            if e_lo is not None:
                i_lo, i_hi = np.maximum(a_lo, e_lo), np.minimum(a_hi, e_hi)
                inter = np.all(i_hi > i_lo, axis=1)
                i_lo, i_hi = i_lo[inter], i_hi[inter]
                for f in (0, 1):
                    hollow_outside[f] -= _box_block_counts(i_lo, i_hi, bool(f))
                hollow_e |= _paint_boxes(grid.shape, i_lo - e_lo, i_hi - e_lo)
    if e_lo is not None:
        if scene is not None:
            mark = context if hollow_e is None else (context | hollow_e)
            np.maximum(grid, np.float32(config.context_value), out=grid, where=mark & ~part)
        coarse_sums, fine_sums = _block_sums(grid, e_lo.astype(np.int64), _FINE_LO)
        sums[0] += coarse_sums
        sums[1] += fine_sums
    ctx = float(np.float32(config.context_value))
    coarse = (sums[0] + ctx * hollow_outside[0]) / float((N_CELLS // COARSE) ** 3)
    fine = (sums[1] + ctx * hollow_outside[1]) / 64.0
    return np.concatenate([coarse.reshape(-1), fine.reshape(-1)]).astype(np.float32)
