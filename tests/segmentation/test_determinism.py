"""Candidate generation repeats bit for bit; the numpy RANSAC finds the plane and depends on the seed only.

Open3D's seeded ``segment_plane`` (0.20, multi-threaded) returned 2 distinct planes in 5 calls on 3 of these 4
scenes, which changed the candidates of 17 of the 115 synthetic scenes between runs; the pipeline now uses
:func:`dme.segmentation.candidates.ransac_plane`.
"""

from __future__ import annotations

import numpy as np
import pytest

from dme.data.synthetic import SyntheticConfig, generate
from dme.segmentation.candidates import SegmentationConfig, generate_candidates, ransac_plane, remove_dominant_planes


@pytest.fixture(scope="module")
def scenes() -> list:
    return list(generate(SyntheticConfig(n_objects=4, seed=11)).scenes.values())


def _same(a, b) -> bool:
    return len(a.candidates) == len(b.candidates) and all(
        np.array_equal(x.indices, y.indices)
        and np.array_equal(x.frame, y.frame)
        and np.array_equal(x.body_normal, y.body_normal)
        for x, y in zip(a.candidates, b.candidates, strict=True)
    )


def test_two_runs_give_identical_candidates(scenes: list) -> None:
    for scene in scenes:
        runs = [generate_candidates(scene.points, scene.sensor_origin) for _ in range(3)]
        assert runs[0].candidates, scene.object_id
        for r in runs[1:]:
            assert np.array_equal(r.kept, runs[0].kept), scene.object_id
            assert _same(r, runs[0]), scene.object_id


def test_plane_removal_repeats(scenes: list) -> None:
    cfg = SegmentationConfig()
    for scene in scenes:
        masks = [remove_dominant_planes(scene.points, cfg, scene.sensor_origin) for _ in range(5)]
        assert (~masks[0]).any(), scene.object_id  # the wall / table is found
        assert all(np.array_equal(m, masks[0]) for m in masks[1:]), scene.object_id


def test_ransac_plane_finds_the_plane() -> None:
    rng = np.random.default_rng(3)
    n_true = np.array([0.3, -0.2, 0.93])
    n_true /= np.linalg.norm(n_true)
    u = np.cross(n_true, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(n_true, u)
    ab = rng.uniform(-0.5, 0.5, (3000, 2))
    plane = 0.4 * n_true + ab[:, :1] * u + ab[:, 1:] * v + rng.normal(0, 0.001, (3000, 1)) * n_true
    clutter = rng.uniform(-0.5, 0.5, (1500, 3))
    pts = np.concatenate([plane, clutter])
    n, d = ransac_plane(pts, 0.005, 150, np.random.default_rng(0))
    n2, d2 = ransac_plane(pts, 0.005, 150, np.random.default_rng(0))
    assert np.array_equal(n, n2) and d == d2  # the same seed gives the same plane, bit for bit
    if n @ n_true < 0:
        n, d = -n, -d
    assert n @ n_true > 0.9999
    assert abs(d + 0.4) < 1e-3
