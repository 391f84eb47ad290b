"""The cropped spreading in dme.grids.spread is bit-identical to convolving the whole 100³ cube.

pytest tests/test_grids_spread_crop.py
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from dme import grids


def spread_whole_cube(counts: np.ndarray, config: grids.GridConfig) -> np.ndarray:
    k = grids.spread_kernel_1d(config)
    out = counts.astype(np.float32, copy=True)
    for axis in range(3):
        out = ndimage.convolve1d(out, k, axis=axis, mode="constant", cval=0.0)
    return out


@pytest.mark.parametrize(
    "points",
    [
        np.random.default_rng(0).normal(scale=0.02, size=(400, 3)),  # a small part near the origin
        np.random.default_rng(1).uniform(-0.13, 0.13, size=(5000, 3)),  # the whole cube (and beyond)
        np.array([[0.1249, 0.1249, -0.125]]),  # one point in a corner cell: the crop touches the faces
        np.array([[0.05, -0.03, 0.0], [0.051, -0.031, 0.001]]),
        np.zeros((0, 3)),
    ],
)
@pytest.mark.parametrize("radius", [5, 2])
def test_cropped_spread_is_bit_identical(points: np.ndarray, radius: int) -> None:
    cfg = grids.GridConfig(spread_radius_cells=radius)
    counts = grids.point_counts(points)
    assert np.array_equal(grids.spread(counts, cfg), spread_whole_cube(counts, cfg))
