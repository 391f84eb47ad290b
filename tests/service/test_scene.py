"""The scene route: segmentation → ranking → embedding → search, per manual step, with scene-frame waypoints.

pytest tests/service/test_scene.py
"""

from __future__ import annotations

import numpy as np
import pytest
from dme_client import DMEClient, ValidationError

from dme.data.types import Trajectory
from dme.geometry.pointcloud_io import ply_bytes
from dme.segmentation.toy import toy_scene
from dme.trajectory import transform


@pytest.fixture(scope="module")
def scene():  # type: ignore[no-untyped-def]
    return toy_scene("box_lever_handle", n_points=20_000, seed=0)


def test_single_instruction_scene(server: str, scene, tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "scene.ply"
    path.write_bytes(ply_bytes(scene.points))
    with DMEClient(server, timeout=120) as c:
        r = c.infer(path, "Pull the handle", k=2, sensor_origin=scene.sensor_origin.tolist())
    assert len(r.steps) == 1
    step = r.steps[0]
    seg = step.segment
    assert len(seg.point_indices) > 0 and seg.point_indices.max() < len(scene.points)
    pts = scene.points[seg.point_indices]
    np.testing.assert_allclose(seg.bbox_min, pts.min(0), atol=1e-6)
    np.testing.assert_allclose(seg.bbox_max, pts.max(0), atol=1e-6)
    np.testing.assert_allclose(step.transform, seg.frame)
    assert len(step.trajectories) == 2
    for hit in step.trajectories:
        wp = hit.waypoints_part
        grip = np.array([{"open": 0, "closed": 1, "holding": 2}[g] for g in wp.gripper], np.int8)
        expect = transform(Trajectory(grip, wp.positions, wp.orientations), seg.frame)
        np.testing.assert_allclose(hit.waypoints_scene.positions, expect.positions, atol=1e-9)
    assert {"segmentation", "ranking", "inputs", "embed_search"} <= set(r.timings_ms)


def test_manual_gives_one_step_per_instruction(server: str, scene) -> None:  # type: ignore[no-untyped-def]
    steps = ["Pull the handle", "Push the lever down"]
    with DMEClient(server, timeout=120) as c:
        r = c.infer(scene.points, steps)
    assert [s.instruction for s in r.steps] == steps
    assert all(len(s.trajectories) == 1 and s.segment.score is not None for s in r.steps)


def test_scene_without_part_sized_segments_is_422(server: str) -> None:
    plane = np.random.default_rng(0).uniform(-1, 1, size=(5000, 3)).astype(np.float32)
    plane[:, 2] = 0.0  # a flat table only
    with DMEClient(server, timeout=60, retries=0) as c, pytest.raises(ValidationError, match="no part-sized segment"):
        c.infer(plane, "Pull the handle")
