"""The sparse :func:`dme.grids.compact_grids` equals the dense reference (:func:`compact_grids_reference`, the
block averages of the 100³ :func:`full_grid`) on random parts, parts with scene context and sensor origin, empty
context, parts at the cube boundary and single-point parts; its numba projection is bit-identical to numpy's.

pytest tests/test_grids_sparse.py
"""

from __future__ import annotations

import numpy as np
import pytest

from dme import grids, grids_reference
from dme.grids import compact_grids
from dme.grids_reference import GridConfig, compact_grids_reference

TOL = 1e-6


def _wall(rng: np.random.Generator, n: int, axis: int, at: float) -> np.ndarray:
    pts = rng.uniform(-0.3, 0.3, (n, 3))
    pts[:, axis] = at + rng.uniform(0.0, 0.01, n)
    return pts


def _scene_case(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    c = rng.uniform(-0.08, 0.08, 3)
    part = c + rng.normal(0, rng.uniform(0.004, 0.02), (int(rng.integers(1, 800)), 3))
    clutter = rng.uniform(-0.4, 0.4, (int(rng.integers(0, 6000)), 3))
    scene = np.concatenate([clutter, _wall(rng, 6000, int(rng.integers(3)), float(rng.uniform(-0.1, 0.1)))])
    o = rng.normal(size=3)
    origin = o / np.linalg.norm(o) * rng.uniform(0.3, 1.5)
    return part, scene, origin


def _check(*args: object, config: GridConfig | None = None) -> None:
    config = config or GridConfig()
    got = compact_grids(*args, config=config)  # type: ignore[arg-type]
    ref = compact_grids_reference(*args, config=config)  # type: ignore[arg-type]
    assert got.shape == (2000,) and got.dtype == np.float32
    assert np.abs(got - ref).max() <= TOL


@pytest.mark.parametrize("seed", range(6))
def test_random_parts_with_scene_context_and_sensor(seed: int) -> None:
    part, scene, origin = _scene_case(seed)
    _check(part)
    _check(part, scene)
    _check(part, scene, origin)


def test_the_ray_fill_is_exercised() -> None:
    # a wall behind the part, seen from the sensor: thousands of hollow cells, most outside the part's box
    rng = np.random.default_rng(7)
    part = rng.normal(0, 0.005, (300, 3))
    wall = _wall(rng, 40_000, 0, 0.02)
    origin = np.array([-0.8, 0.05, 0.02])
    hollow = grids_reference.hollow_behind(wall[np.all(np.abs(wall) < 0.375, axis=1)], origin, GridConfig())
    assert hollow.sum() > 100_000
    _check(part, wall, origin)
    no_rays = compact_grids(part, wall)
    assert np.abs(compact_grids(part, wall, origin) - no_rays).max() > 0.01


@pytest.mark.parametrize(
    "part",
    [
        np.array([[0.01, 0.02, -0.03]]),  # one point
        np.array([[0.1249, 0.1249, -0.125]]),  # the corner cell: boxes clipped at the cube's faces
        np.array([[-0.125, 0.0, 0.1249], [-0.124, 0.001, 0.124]]),
        np.random.default_rng(3).uniform(-0.13, 0.13, (3000, 3)),  # the whole cube and beyond
        np.array([[0.3, 0.0, 0.0]]),  # outside the cube: nothing of the part lands
        np.zeros((0, 3)),
    ],
)
def test_boundary_and_degenerate_parts(part: np.ndarray) -> None:
    _, scene, origin = _scene_case(11)
    _check(part)
    _check(part, scene)
    _check(part, scene, origin)


def test_empty_context_and_sensor_near_the_cube() -> None:
    part, scene, _ = _scene_case(12)
    _check(part, np.zeros((0, 3)), np.array([0.0, 0.0, -1.0]))
    _check(part, scene, np.array([0.0, 0.05, 0.1]))  # sensor inside the cube: no ray fill
    _check(part, scene[:1], np.array([0.0, 0.0, -1.0]))


@pytest.mark.parametrize(
    "config",
    [GridConfig(spread_radius_cells=2), GridConfig(context_distance_m=0.0), GridConfig(fill_depth_m=0.05)],
)
def test_other_configs(config: GridConfig) -> None:
    part, scene, origin = _scene_case(13)
    _check(part, scene, origin, config=config)


def test_coarse_grid_is_the_first_half() -> None:
    part, _, _ = _scene_case(14)
    np.testing.assert_array_equal(grids.coarse_grid(part).reshape(-1), compact_grids_reference(part)[:1000])


def test_numba_projection_matches_numpy_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.4, 0.4, (20_000, 3)).astype(np.float32)
    rays = grids_reference.sensor_rays(np.array([0.3, -0.8, 0.5]))
    assert rays is not None
    uv, depth, front = rays.project(pts)
    o32 = rays.origin.astype(np.float32)
    for n in range(0, len(pts), 97):
        u, v, d, f = grids._project_one(pts[n, 0], pts[n, 1], pts[n, 2], o32, rays.basis, np.float32(rays.bin_size))
        assert (u, v, f) == (uv[n, 0], uv[n, 1], front[n]) and np.float32(d) == depth[n]


@pytest.mark.parametrize("seed", range(8))
def test_numba_spread_matches_scipy_bit_for_bit(seed: int) -> None:
    """The sparse path's vectorised spreading reproduces the reference's three ``ndimage.convolve1d`` passes
    exactly, on boxes thinner than the kernel too."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    shape = tuple(int(s) for s in rng.integers(1, 40, 3))
    sub = np.zeros(shape, np.float32)
    n = int(rng.integers(1, 500))
    np.add.at(sub, tuple(rng.integers(0, s, n) for s in shape), rng.integers(1, 6, n).astype(np.float32))
    config = GridConfig(spread_radius_cells=int(rng.integers(1, 7)), spread_decay_cells=float(rng.uniform(0.5, 2)))
    k = grids.spread_kernel_1d(config)
    ref = sub
    for axis in range(3):
        ref = ndimage.convolve1d(ref, k, axis=axis, mode="constant", cval=0.0)
    got = grids._spread_box(sub, k)
    assert got.dtype == np.float32 and got.shape == shape
    assert np.array_equal(got, ref)


def test_block_sums_match_reshape_sums() -> None:
    """The numba block sums of a box placed at ``lo`` equal summing the blocks of the whole cube."""
    rng = np.random.default_rng(3)
    box = rng.random((23, 37, 15)).astype(np.float32)
    lo = np.array([4, 51, 33])
    cube = np.zeros((100, 100, 100), np.float64)
    cube[4:27, 51:88, 33:48] = box
    coarse, fine = grids._block_sums(box, lo, grids._FINE_LO)
    np.testing.assert_allclose(coarse, cube.reshape(10, 10, 10, 10, 10, 10).sum(axis=(1, 3, 5)), rtol=1e-12)
    central = cube[30:70, 30:70, 30:70].reshape(10, 4, 10, 4, 10, 4).sum(axis=(1, 3, 5))
    np.testing.assert_allclose(fine, central, rtol=1e-12)
