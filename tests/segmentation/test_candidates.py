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


def _noisy(pts: np.ndarray, rng: np.random.Generator, sigma_1m: float = 0.0025) -> np.ndarray:
    """RealSense-like depth noise along the rays from a sensor at the origin: σ = sigma_1m · r²."""
    ray = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    return pts + ray * rng.normal(0, 1, (len(pts), 1)) * sigma_1m * np.sum(pts**2, axis=1, keepdims=True)


def test_background_band_follows_the_depth_noise() -> None:
    """A wall 1.6 m away (σ ≈ 6.4 mm) behind an object: a fixed 8 mm band leaves the wall's noisy returns behind
    (scattered points that DoN then fires on); the range-dependent band removes the wall and keeps the object."""
    from dme.segmentation.candidates import remove_dominant_planes

    rng = np.random.default_rng(0)
    wall = np.column_stack([rng.uniform(-0.6, 0.6, 60_000), np.full(60_000, 1.6), rng.uniform(-0.5, 0.5, 60_000)])
    thing = rng.uniform([-0.15, 1.2, -0.15], [0.15, 1.45, 0.15], (30_000, 3))  # 15–40 cm in front of the wall
    pts = _noisy(np.concatenate([wall, thing]), rng)
    is_wall = np.arange(len(pts)) < len(wall)
    fixed = remove_dominant_planes(pts, SegmentationConfig(plane_noise_1m=0.0), np.zeros(3))
    ranged = remove_dominant_planes(pts, SegmentationConfig(), np.zeros(3))
    assert np.mean(fixed[is_wall]) > 0.1  # > 10 % of the wall survives the fixed band
    assert np.mean(ranged[is_wall]) < 0.02
    assert np.all(ranged[~is_wall])


def test_noise_patches_are_not_candidates() -> None:
    """A candidate whose points stand, at the median, less than one noise σ above its body surface is a patch of the
    surface; a knob 3 cm out of it is not; a candidate without a fitted surface is kept."""
    from dme.segmentation.candidates import _noise_patch

    rng = np.random.default_rng(0)
    cfg = SegmentationConfig(patch_noise_k=1.0)  # off by default (docs/results.md, "Scene path")
    sigma = cfg.plane_noise_1m * 1.5**2  # at the candidates' range, 1.5 m
    xz = rng.uniform(-0.02, 0.02, (200, 2))
    patch = np.column_stack([xz[:, 0], 1.5 + np.abs(rng.normal(0, sigma, 200)), xz[:, 1]])  # above the surface
    knob = patch + np.array([0.0, -0.03, 0.0])  # 3 cm towards the sensor
    kpts = np.concatenate([patch, knob])
    n, surface = np.array([0.0, -1.0, 0.0]), np.array([0.0, 1.5 + 0.5 * sigma, 0.0])  # normal towards the sensor
    origin = np.zeros(3)
    assert _noise_patch(kpts, (0, np.arange(200), n, surface), origin, cfg)
    assert not _noise_patch(kpts, (0, np.arange(200, 400), n, surface), origin, cfg)
    assert not _noise_patch(kpts, (0, np.arange(200), n, None), origin, cfg)
    raised = np.concatenate([kpts, patch + np.array([0.0, -1.5 * sigma, 0.0])])  # ≈ 1.3 σ above the surface
    assert not _noise_patch(raised, (0, np.arange(400, 600), n, surface), origin, cfg)
    assert _noise_patch(raised, (0, np.arange(400, 600), n, surface), origin, replace(cfg, patch_noise_k=2.0))


def test_sparse_scales_reach_the_minimum_radius() -> None:
    from dme.segmentation.candidates import ScaleParams, sparse_scales

    scales = (ScaleParams(0.010, 0.040, 0.2, 0.009), ScaleParams(0.016, 0.070, 0.15, 0.013))
    assert sparse_scales(scales, 0.009) == scales  # a dense view keeps them
    small, large = sparse_scales(scales, 0.012)
    assert small == ScaleParams(pytest.approx(0.012), pytest.approx(0.048), 0.2, pytest.approx(0.0108))
    assert large == scales[1]  # already wider than the minimum


SPARSE_SENSOR = np.array([0.1, -1.0, 0.6])


def _sparse_face_with(
    knob_size: tuple[float, float, float],
    half_width: float = 0.35,
    rows: tuple[float, float] = (0.0, 0.9),
    sides: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """(points, knob mask): a face (x within ±``half_width``, z in ``rows``) about 1 m from the sensor sampled every
    5.5 mm with RealSense-like noise along the rays (σ = 2.5 mm · r²; a kitchen unit in a 30k-point view) and a
    box-shaped knob of ``knob_size`` (width, height, depth out of the face) at z = 0.4 m: its front and, with
    ``sides``, its left and right sides."""
    w, h, d = knob_size
    step = 0.0055
    xs, zs = np.meshgrid(np.arange(-half_width, half_width, step), np.arange(*rows, step), indexing="ij")
    face = np.stack([xs.ravel(), np.zeros(xs.size), zs.ravel()], axis=1)
    front = np.meshgrid(np.arange(-w / 2, w / 2, step), np.arange(0.4, 0.4 + h, step), indexing="ij")
    side = np.meshgrid(np.arange(-d, 0.0, step), np.arange(0.4, 0.4 + h, step), indexing="ij")
    knob = np.concatenate(
        [np.stack([front[0].ravel(), np.full(front[0].size, -d), front[1].ravel()], axis=1)]
        + [np.stack([np.full(side[0].size, x), side[0].ravel(), side[1].ravel()], axis=1) for x in (-w / 2, w / 2)]
        * sides
    )
    rng = np.random.default_rng(0)
    pts = np.concatenate([face, knob])
    ray = pts - SPARSE_SENSOR
    r = np.linalg.norm(ray, axis=1)
    pts += ray / r[:, None] * rng.normal(scale=0.0025 * r**2)[:, None]
    return pts, np.arange(len(pts)) >= len(face)


def test_sparse_view_has_no_noise_candidates() -> None:
    """On a sparse face small-radius normals over a handful of neighbours follow the noise and DoN fires all over
    it; radii of at least 3 spacings (SegmentationConfig.don_spacings) leave the 5 cm knob and hardly anything else."""
    pts, is_knob = _sparse_face_with((0.05, 0.05, 0.035))
    origin = SPARSE_SENSOR
    cfg = SegmentationConfig(remove_planes=False, max_points=len(pts))
    fixed = generate_candidates(pts, origin, cfg).candidates
    adapted = generate_candidates(pts, origin, replace(cfg, don_spacings=3.0)).candidates
    assert len(fixed) > 30  # noise
    assert len(adapted) <= 5
    assert max(candidate_iou(c.indices, is_knob) for c in adapted) >= 0.7


def test_sparse_view_falls_back_to_the_fixed_radii() -> None:
    """A 3 cm plate standing 2 cm out of the sparse face, its sides unseen: the widened radii smooth it away (no
    candidate at all), so the fixed radii are used, and they find it."""
    from dme.segmentation.candidates import sparse_scales
    from dme.segmentation.panels import point_spacing

    pts, is_button = _sparse_face_with((0.03, 0.03, 0.02), half_width=0.2, rows=(0.2, 0.6), sides=False)
    cfg = SegmentationConfig(remove_planes=False, max_points=len(pts))
    spacing = point_spacing(voxel_downsample(pts, cfg.voxel_size)[0])
    wide = replace(cfg, scales=sparse_scales(cfg.scales, 3.0 * spacing))
    assert wide.scales != cfg.scales
    assert generate_candidates(pts, SPARSE_SENSOR, wide).candidates == []  # the widened radii alone
    fixed = generate_candidates(pts, SPARSE_SENSOR, cfg).candidates
    adapted = generate_candidates(pts, SPARSE_SENSOR, replace(cfg, don_spacings=3.0)).candidates
    assert len(adapted) == len(fixed)
    assert max(candidate_iou(c.indices, is_button) for c in adapted) >= 0.9
