"""Candidate generation: DoN finds the knob, parts of a box scene, index mapping, voxel parity with Open3D."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import open3d as o3d
import pytest

from dme.geometry.pointcloud_io import PointCloudError
from dme.segmentation.candidates import (
    SegmentationConfig,
    candidate_iou,
    estimate_sensor_origin,
    generate_candidates,
    principal_extent,
    voxel_downsample,
)
from dme.segmentation.toy import toy_scene


def _best_iou(scene, result, part: int) -> tuple[float, int]:
    truth = scene.labels == part
    ious = [candidate_iou(c.indices, truth) for c in result.candidates]
    return (max(ious), int(np.argmax(ious))) if ious else (0.0, -1)


def test_don_finds_the_knob_on_a_plane() -> None:
    scene = toy_scene("panel_knob", n_points=20_000)
    result = generate_candidates(scene.points, scene.sensor_origin)
    iou, best = _best_iou(scene, result, 0)
    assert iou >= 0.5
    # the plane itself is never a candidate (too big for a hand)
    assert all(principal_extent(c.points) <= SegmentationConfig().max_extent + 1e-6 for c in result.candidates)
    # indices refer to the input cloud
    c = result.candidates[best]
    np.testing.assert_array_equal(c.points, scene.points[c.indices])


def test_box_scene_finds_lever_and_handle_not_wall_or_table() -> None:
    scene = toy_scene("box_lever_handle", n_points=100_000)
    result = generate_candidates(scene.points, scene.sensor_origin)
    for part in (0, 1):
        assert _best_iou(scene, result, part)[0] >= 0.5, scene.part_names[part]
    background = scene.labels == -2
    for c in result.candidates:  # background planes are removed before clustering
        assert np.mean(background[c.indices]) < 0.5


def test_without_sensor_origin_and_without_plane_removal() -> None:
    scene = toy_scene("panel_knob", n_points=20_000)
    assert np.allclose(estimate_sensor_origin(scene.points), 0.0)  # the cloud is in the sensor frame
    result = generate_candidates(scene.points, None, SegmentationConfig(remove_planes=False))
    assert _best_iou(scene, result, 0)[0] >= 0.5


def test_candidate_frames_follow_the_convention() -> None:
    scene = toy_scene("panel_knob", n_points=20_000)
    result = generate_candidates(scene.points, scene.sensor_origin)
    _iou, best = _best_iou(scene, result, 0)
    T = result.candidates[best].frame
    R = T[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) > 0
    # the panel faces the sensor (−y in the scene frame): z ≈ −y, x = up × z = +x (the user's right), y = up
    assert R[:, 2] @ np.array([0, -1.0, 0]) > 0.98
    assert R[:, 0] @ np.array([1.0, 0, 0]) > 0.98
    # origin on the panel (y = 0.8 m) under the knob centre (x = 0.05, z = −0.02)
    np.testing.assert_allclose(T[:3, 3], [0.05, 0.8, -0.02], atol=0.006)


def test_voxel_downsample_matches_open3d() -> None:
    pts = np.random.default_rng(1).uniform(0, 0.3, (5000, 3))
    ours, inv = voxel_downsample(pts, 0.02)
    ref = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(0.02).points)
    assert ours.shape == ref.shape
    np.testing.assert_allclose(np.unique(ours.round(9), axis=0), np.unique(ref.round(9), axis=0), atol=1e-9)
    np.testing.assert_allclose(ours[inv].mean(axis=0), pts.mean(axis=0), atol=1e-9)  # averages per cell


def test_two_parameter_sets_are_combined_without_duplicates() -> None:
    scene = toy_scene("box_lever_handle", n_points=60_000)
    cfg = SegmentationConfig()
    combined = generate_candidates(scene.points, scene.sensor_origin, cfg).candidates

    def iou(a, b) -> float:
        inter = np.intersect1d(a.indices, b.indices).size
        return inter / (len(a) + len(b) - inter)

    for i, a in enumerate(combined):  # no near-duplicates left
        assert all(iou(a, b) < cfg.dedup_iou for b in combined[i + 1 :])
    for scale in cfg.scales:  # every candidate of each parameter set is represented
        single = generate_candidates(scene.points, scene.sensor_origin, replace(cfg, scales=(scale,))).candidates
        assert single
        for a in single:
            assert max(iou(a, b) for b in combined) >= cfg.dedup_iou


def test_bad_scene_is_refused() -> None:
    with pytest.raises(PointCloudError, match="same position"):
        generate_candidates(np.ones((100, 3)))
