"""Occupancy grids of a part point cloud, the readable dense numpy reference (docs/method.md §3 "Occupancy grid").

    from dme.grids_reference import compact_grids_reference, full_grid
    g = full_grid(part_points, scene_points, sensor_origin)     # (100,100,100) float32 in [0, 1]
    x = compact_grids_reference(part_points)                     # (2000,) the network's input, the slow way

* :func:`full_grid` — 100³ cells of 0.25 cm over the 25 cm cube ``[−0.125, 0.125)³`` of the part frame: point
  counts, each count spread to its neighbours with ``exp(−d/λ)`` (a separable kernel, ``d`` the L1 offset in cells,
  within ``spread_radius`` cells per axis), divided by the maximum; cells holding only scene (non-part) points
  near the part get ``context_value`` (0.2); the hollow space behind scene surfaces, seen from the sensor, gets the
  same value (a z-buffer over rays from the sensor origin — every cell farther along its ray than the first scene
  surface on that ray is filled, up to ``fill_depth``).
* :func:`coarse_from_full` — the real pack's 10³ layout (2.5 cm cells; ``grid[i, j, k]`` is the cell
  ``x ∈ [−0.125 + 0.025 i, −0.1 + 0.025 i)``), the 10³ block average of :func:`full_grid`.
* :func:`compact_from_full` / :func:`compact_grids_reference` — the network's 2000-d point-cloud input: the 10³
  block average of the full cube (2.5 cm) and the 4³ block average of the central 40³ cells (1 cm),
  docs/method.md §3's guess.

The fast path the model uses is :mod:`dme.grids` (sparse, numba kernels), bit-identical to this reference
(``tests/test_grids_sparse.py``). All points (part, scene, sensor origin) are in the **part frame**; use
:func:`to_part_frame` for scene-frame points. Tests: ``pytest tests/test_grids.py tests/test_grids_sparse.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

N_CELLS = 100  # cells per axis of the full grid
CELL_M = 0.0025  # side of a full-grid cell, metres
HALF_EXTENT_M = N_CELLS * CELL_M / 2  # 0.125 m
COARSE = 10  # cells per axis of the compact grids


@dataclass(frozen=True)
class GridConfig:
    """Constants of the full grid that the paper leaves open (decay, radius, context distance, fill depth)."""

    spread_decay_cells: float = 1.0  # λ of exp(−d/λ), d in cells (CJ's exp(−‖offset‖) has λ = 1)
    spread_radius_cells: int = 5  # kernel half-width per axis (CJ: ±5)
    context_value: float = 0.2  # value of scene-only cells near the part and of ray-traced hollow space
    context_distance_m: float = 0.025  # "within some distance of the part" (Chebyshev distance to a part cell)
    fill_depth_m: float = 0.25  # how far behind a surface the hollow fill reaches


def to_part_frame(points: np.ndarray, T_scene_part: np.ndarray) -> np.ndarray:
    """Map scene-frame points (N,3) into the part frame given ``Part.frame`` = T_scene_part."""
    T = np.asarray(T_scene_part, np.float64)
    R, t = T[:3, :3], T[:3, 3]
    return ((np.asarray(points, np.float64) - t) @ R).astype(np.float32)


def cell_indices(points: np.ndarray) -> np.ndarray:
    """Flat indices of the cells holding ``points``, points outside the cube dropped."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    ijk = np.floor((p + HALF_EXTENT_M) / CELL_M).astype(np.int64)
    inside = np.all((ijk >= 0) & (ijk < N_CELLS), axis=1)
    ijk = ijk[inside]
    return (ijk[:, 0] * N_CELLS + ijk[:, 1]) * N_CELLS + ijk[:, 2]


def point_counts(points: np.ndarray) -> np.ndarray:
    """(100,100,100) float32 number of points per cell."""
    flat = np.bincount(cell_indices(points), minlength=N_CELLS**3)
    return flat.reshape(N_CELLS, N_CELLS, N_CELLS).astype(np.float32)


def spread_kernel_1d(config: GridConfig = GridConfig()) -> np.ndarray:
    """The 1-D factor of the separable spreading kernel: exp(−|d|/λ) for d = −r..r."""
    d = np.arange(-config.spread_radius_cells, config.spread_radius_cells + 1, dtype=np.float64)
    return np.exp(-np.abs(d) / config.spread_decay_cells).astype(np.float32)


def spread(counts: np.ndarray, config: GridConfig = GridConfig()) -> np.ndarray:
    """Distribute each cell's count to its neighbours (zero padding at the cube's faces).

    Only the bounding box of the occupied cells grown by the kernel radius is convolved: everything outside it
    is zero, and inside it every output sums the same taps in the same order, so the result is bit-identical to
    convolving the whole cube (a part fills a small corner of it: ~10× faster for a 5 cm part)."""
    k = spread_kernel_1d(config)
    out = counts.astype(np.float32, copy=True)
    nz = np.nonzero(out)
    if not nz[0].size:
        return out
    r = config.spread_radius_cells
    box = tuple(
        slice(max(0, int(i.min()) - r), min(n, int(i.max()) + r + 1)) for i, n in zip(nz, out.shape, strict=True)
    )
    sub = out[box]
    for axis in range(3):
        sub = ndimage.convolve1d(sub, k, axis=axis, mode="constant", cval=0.0)
    out[box] = sub
    return out


@dataclass(frozen=True)
class Rays:
    """The z-buffer's camera: origin, basis (columns: depth axis, image axes; float32), angular bin size."""

    origin: np.ndarray  # (3,) float64
    basis: np.ndarray  # (3,3) float32
    bin_size: float

    def project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(bins (N,2) int64, depth (N,) float32, in front (N,) bool) of points (N,3)."""
        rel = (p.astype(np.float32) - self.origin.astype(np.float32)) @ self.basis
        z = rel[:, 0]
        front = z > 1e-6
        zz = np.where(front, z, 1.0)
        u = np.floor(rel[:, 1] / zz / self.bin_size).astype(np.int64)
        v = np.floor(rel[:, 2] / zz / self.bin_size).astype(np.int64)
        depth = np.linalg.norm(rel, axis=1)
        return np.stack([u, v], 1), depth, front


def sensor_rays(sensor_origin: np.ndarray) -> Rays | None:
    """Rays from the sensor binned by their gnomonic projection onto the plane facing the grid centre, a bin being
    one cell's angular size at the grid centre; None when the sensor is inside/near the cube (no sensible fill)."""
    o = np.asarray(sensor_origin, np.float64).reshape(3)
    axis = -o  # towards the grid centre (the part-frame origin)
    dist_c = float(np.linalg.norm(axis))
    if dist_c < 2 * HALF_EXTENT_M:
        return None
    axis /= dist_c
    e1 = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    basis = np.stack([axis, e1, e2], 1).astype(np.float32)
    return Rays(o, basis, CELL_M / dist_c)


def hollow_behind(scene_points: np.ndarray, sensor_origin: np.ndarray, config: GridConfig) -> np.ndarray:
    """Boolean (100,100,100): cells farther from the sensor than the first scene surface on their ray.

    A z-buffer: rays are binned by their gnomonic projection onto the plane facing the grid centre, with a bin
    of one cell's angular size at the grid centre; per bin the nearest scene point gives the surface depth.
    """
    rays = sensor_rays(sensor_origin)
    if rays is None:  # sensor inside/near the cube: rays are not a sensible fill model
        return np.zeros((N_CELLS,) * 3, bool)
    project = rays.project
    centers = (np.arange(N_CELLS, dtype=np.float32) + 0.5) * CELL_M - HALF_EXTENT_M
    grid_pts = np.stack(np.meshgrid(centers, centers, centers, indexing="ij"), -1).reshape(-1, 3)
    uv_c, depth_c, front_c = project(grid_pts)
    uv_s, depth_s, front_s = project(scene_points)
    lo = uv_c.min(0)
    span = uv_c.max(0) - lo + 1
    inside = front_s & np.all((uv_s >= lo) & (uv_s < lo + span), axis=1)
    zbuf = np.full(int(span[0] * span[1]), np.inf, np.float32)
    bins_s = (uv_s[inside, 0] - lo[0]) * span[1] + (uv_s[inside, 1] - lo[1])
    np.minimum.at(zbuf, bins_s, depth_s[inside])
    surface = zbuf[(uv_c[:, 0] - lo[0]) * span[1] + (uv_c[:, 1] - lo[1])]
    behind = front_c & (depth_c > surface + CELL_M) & (depth_c <= surface + config.fill_depth_m)
    return behind.reshape((N_CELLS,) * 3)


def full_grid(
    part_points: np.ndarray,
    scene_points: np.ndarray | None = None,
    sensor_origin: np.ndarray | None = None,
    config: GridConfig = GridConfig(),
) -> np.ndarray:
    """(100,100,100) float32 grid in [0, 1]. ``scene_points``: the scene's *other* points (not this part's),
    part frame; ``sensor_origin``: the camera position in the part frame (enables the ray-traced fill)."""
    counts = point_counts(part_points)
    grid = spread(counts, config)
    m = float(grid.max())
    if m > 0:
        grid /= m
    if scene_points is not None and len(scene_points):
        scene = np.asarray(scene_points, np.float32).reshape(-1, 3)
        # crop to a margin around the cube first: the rest cannot land in a cell (cheap for 300k-point scenes)
        margin = HALF_EXTENT_M + config.fill_depth_m if sensor_origin is not None else HALF_EXTENT_M
        scene = scene[np.all(np.abs(scene) < margin, axis=1)]
        part_cells = counts > 0
        r = max(0, round(config.context_distance_m / CELL_M))
        near = ndimage.maximum_filter(part_cells, size=2 * r + 1, mode="constant") if r else part_cells
        scene_only = (point_counts(scene) > 0) & ~part_cells & near
        if sensor_origin is not None and len(scene):
            scene_only |= hollow_behind(scene, np.asarray(sensor_origin), config) & ~part_cells
        np.maximum(grid, np.float32(config.context_value), out=grid, where=scene_only)
    return grid


def block_average(grid: np.ndarray, block: int) -> np.ndarray:
    """Average over non-overlapping ``block``³ blocks of a cubic grid."""
    n = grid.shape[0] // block
    return grid.reshape(n, block, n, block, n, block).mean(axis=(1, 3, 5), dtype=np.float64).astype(np.float32)


def coarse_from_full(full: np.ndarray) -> np.ndarray:
    """The 10³ grid of 2.5 cm cells (the real pack's layout) from a full grid."""
    return block_average(full, N_CELLS // COARSE)


def fine_from_full(full: np.ndarray) -> np.ndarray:
    """The 10³ grid of 1 cm cells over the central 10 cm cube (4³ blocks of the central 40³ cells)."""
    lo = (N_CELLS - 4 * COARSE) // 2
    return block_average(full[lo : lo + 4 * COARSE, lo : lo + 4 * COARSE, lo : lo + 4 * COARSE], 4)


def compact_from_full(full: np.ndarray) -> np.ndarray:
    """(2000,) float32: [2.5 cm 10³ grid, 1 cm 10³ grid], each flattened in (i, j, k) order."""
    return np.concatenate([coarse_from_full(full).reshape(-1), fine_from_full(full).reshape(-1)])


def compact_grids_reference(
    part_points: np.ndarray,
    scene_points: np.ndarray | None = None,
    sensor_origin: np.ndarray | None = None,
    config: GridConfig = GridConfig(),
) -> np.ndarray:
    """(2000,) float32 the slow obvious way: the block averages of the dense 100³ :func:`full_grid` (tests only)."""
    return compact_from_full(full_grid(part_points, scene_points, sensor_origin, config))
