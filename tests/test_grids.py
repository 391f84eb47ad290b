"""Tests of dme/grids.py: cell placement, symmetric spreading, coarse = block average, context and ray fill."""

from __future__ import annotations

import numpy as np

from dme import grids
from dme.grids import CELL_M, GridConfig, coarse_grid, compact_grids, full_grid


def _center_of(i: int, j: int, k: int) -> np.ndarray:
    return (np.array([i, j, k], np.float64) + 0.5) * CELL_M - 0.125


def test_single_point_lands_in_its_cell() -> None:
    counts = grids.point_counts(_center_of(3, 50, 97)[None])
    assert counts.sum() == 1 and counts[3, 50, 97] == 1
    # cell boundaries: x = −0.125 is in cell 0, x = 0.125 is outside, x = 0 is in cell 50
    pts = np.array([[-0.125, 0.0, 0.0], [0.125, 0.0, 0.0], [0.0, -0.0001, 0.1249]])
    c = grids.point_counts(pts)
    assert c.sum() == 2 and c[0, 50, 50] == 1 and c[50, 49, 99] == 1


def test_spreading_is_symmetric_and_peaks_at_the_point() -> None:
    g = full_grid(_center_of(50, 50, 50)[None])
    assert g.max() == 1.0 and g[50, 50, 50] == 1.0
    win = g[45:56, 45:56, 45:56]
    for axis in range(3):
        np.testing.assert_array_equal(win, np.flip(win, axis=axis))
    np.testing.assert_array_equal(win, win.transpose(1, 0, 2))
    # exp(−d/λ) with d the L1 offset in cells; zero beyond the radius
    np.testing.assert_allclose(g[51, 50, 50], np.exp(-1.0), rtol=1e-6)
    np.testing.assert_allclose(g[52, 49, 50], np.exp(-3.0), rtol=1e-6)
    assert g[56, 50, 50] == 0.0 and g[55, 50, 50] > 0.0


def test_coarse_grid_is_the_block_average_of_the_full_grid() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(0, 0.03, (2000, 3))
    full = full_grid(pts)
    coarse = coarse_grid(pts)
    assert coarse.shape == (10, 10, 10) and coarse.dtype == np.float32
    ref = np.array(
        [
            [
                [full[10 * i : 10 * i + 10, 10 * j : 10 * j + 10, 10 * k : 10 * k + 10].mean() for k in range(10)]
                for j in range(10)
            ]
            for i in range(10)
        ]
    )
    np.testing.assert_allclose(coarse, ref, rtol=1e-5, atol=1e-7)
    comp = compact_grids(pts)
    assert comp.shape == (2000,)
    np.testing.assert_array_equal(comp[:1000], coarse.reshape(-1))
    np.testing.assert_allclose(comp[1000:].reshape(10, 10, 10)[0, 0, 0], full[30:34, 30:34, 30:34].mean(), rtol=1e-5)


def test_scene_only_cells_near_the_part_get_context_value() -> None:
    part = _center_of(50, 50, 50)[None]
    near, far = _center_of(55, 50, 50), _center_of(90, 50, 50)
    cfg = GridConfig(spread_radius_cells=1)
    g = full_grid(part, scene_points=np.stack([near, far]), config=cfg)
    assert g[55, 50, 50] == np.float32(0.2)
    assert g[90, 50, 50] == 0.0
    assert g[50, 50, 50] == 1.0  # part cells keep their value


def test_ray_traced_fill_behind_a_wall() -> None:
    # a wall of scene points at x = 0.05 m facing a sensor on the −x side; the space behind it (x > 0.05) fills
    ys, zs = np.meshgrid(np.linspace(-0.12, 0.12, 200), np.linspace(-0.12, 0.12, 200))
    wall = np.stack([np.full(ys.size, 0.05), ys.ravel(), zs.ravel()], 1)
    part = _center_of(20, 50, 50)[None]
    g = full_grid(part, scene_points=wall, sensor_origin=np.array([-1.0, 0.0, 0.0]), config=GridConfig())
    x_behind = int((0.05 + 0.125) / CELL_M) + 5
    assert g[x_behind, 50, 50] == np.float32(0.2)
    assert g[x_behind + 20, 30, 70] == np.float32(0.2)
    assert g[60, 50, 50] == 0.0  # in front of the wall, far from the part: empty
    g_no_sensor = full_grid(part, scene_points=wall, config=GridConfig())
    assert g_no_sensor[x_behind, 50, 50] == 0.0
