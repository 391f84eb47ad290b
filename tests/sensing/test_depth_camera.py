"""The simulated depth camera against analytic cases: a plane at a known distance, occlusion, labels, artefacts."""

from __future__ import annotations

import numpy as np
import pytest

from dme.sensing import DepthCameraConfig, LabelledMesh, SensorPose, render_depth_view

SMALL = {"width": 160, "height": 90}


def _quad(center: tuple[float, float, float], half: float, normal_axis: int, label: int) -> LabelledMesh:
    """A square of side 2*half centred at ``center``, perpendicular to world axis ``normal_axis``."""
    a, b = [i for i in range(3) if i != normal_axis]
    corners = np.zeros((4, 3))
    for k, (sa, sb) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        corners[k, a], corners[k, b] = sa * half, sb * half
    corners += np.asarray(center)
    return LabelledMesh(corners, np.array([[0, 1, 2], [0, 2, 3]]), label)


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float], label: int) -> LabelledMesh:
    import open3d as o3d

    size = np.subtract(hi, lo)
    m = o3d.geometry.TriangleMesh.create_box(*size)
    m.translate(np.asarray(lo, float))
    return LabelledMesh(np.asarray(m.vertices), np.asarray(m.triangles), label)


# the sensor at the origin looking along +y: a wall (normal y) at y = 1 is at z-depth 1 everywhere
FACING = SensorPose((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))


def test_plane_at_known_distance_ideal() -> None:
    view = render_depth_view([_quad((0, 1.0, 0), 5.0, 1, 3)], FACING, DepthCameraConfig.ideal(**SMALL))
    assert len(view.points) == 160 * 90  # the plane fills the image
    np.testing.assert_allclose(view.points[:, 1], 1.0, atol=1e-5)
    assert set(np.unique(view.labels)) == {3}
    np.testing.assert_array_equal(view.sensor_origin, [0, 0, 0])


def test_plane_noise_matches_sigma_at_one_metre() -> None:
    cfg = DepthCameraConfig(**SMALL, speckle_dropout=0.0, n_holes=(0, 0), jitter_sigma=0.0)
    view = render_depth_view([_quad((0, 1.0, 0), 5.0, 1, 1)], FACING, cfg, seed=1)
    err = view.points[:, 1] - 1.0  # z-depth error of a fronto-parallel plane
    assert abs(err.mean()) < 3e-4
    assert 0.0022 < err.std() < 0.0028  # sigma = 2.5 mm at 1 m
    far = render_depth_view([_quad((0, 2.0, 0), 9.0, 1, 1)], FACING, cfg, seed=1)
    assert 3.5 < (far.points[:, 1] - 2.0).std() / err.std() < 4.5  # grows with range squared


def test_fields_of_view_span_the_image() -> None:
    cfg = DepthCameraConfig.ideal(**SMALL)
    view = render_depth_view([_quad((0, 1.0, 0), 5.0, 1, 1)], FACING, cfg)
    half_w = np.tan(np.radians(cfg.hfov_deg / 2))
    half_h = np.tan(np.radians(cfg.vfov_deg / 2))
    assert abs(view.points[:, 0].max() - half_w) < 2 * half_w / cfg.width
    assert abs(view.points[:, 2].max() - half_h) < 2 * half_h / cfg.height
    # image row 0 is the top of the view (world +z), column 0 its left (world -x)
    top = view.pixels[:, 0] == 0
    left = view.pixels[:, 1] == 0
    assert view.points[top, 2].min() > 0 and view.points[left, 0].max() < 0


def test_box_occludes_the_wall_behind_it() -> None:
    wall = _quad((0, 1.5, 0), 5.0, 1, 1)
    box = _box((-0.1, 0.9, -0.1), (0.1, 1.1, 0.1), 2)
    view = render_depth_view([wall, box], FACING, DepthCameraConfig.ideal(**SMALL))
    on_box = view.labels == 2
    assert on_box.sum() > 50
    np.testing.assert_allclose(view.points[on_box, 1], 0.9, atol=1e-5)  # the front face
    # no wall point in the box's shadow (the cone behind the front face)
    wall_pts = view.points[view.labels == 1]
    scaled = wall_pts[:, [0, 2]] / wall_pts[:, 1:2] * 0.9
    assert not np.any(np.all(np.abs(scaled) < 0.099, axis=1))


def test_deterministic_and_finite() -> None:
    meshes = [_quad((0, 1.5, 0), 5.0, 1, 1), _box((-0.1, 0.9, -0.1), (0.1, 1.1, 0.1), 2)]
    pose = SensorPose((0.2, 0.0, 0.4), (0.0, 1.0, 0.0))
    a = render_depth_view(meshes, pose, DepthCameraConfig(**SMALL), seed=7)
    b = render_depth_view(meshes, pose, DepthCameraConfig(**SMALL), seed=7)
    c = render_depth_view(meshes, pose, DepthCameraConfig(**SMALL), seed=8)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert np.isfinite(a.points).all() and a.points.dtype == np.float32
    assert len(a.points) != len(c.points) or not np.array_equal(a.points, c.points)


def test_grazing_returns_are_lost() -> None:
    # a floor seen from 0.3 m above: incidence grows more grazing towards the horizon
    floor = _quad((0, 5.0, -0.3), 10.0, 2, 1)
    pose = SensorPose((0.0, 0.0, 0.0), (0.0, 1.0, -0.05))
    ideal = render_depth_view([floor], pose, DepthCameraConfig.ideal(**SMALL, max_range=20.0))
    graze = render_depth_view(
        [floor],
        pose,
        DepthCameraConfig.ideal(
            **SMALL, max_range=20.0, grazing_cos_min=0.07, grazing_cos_partial=0.25, grazing_drop_max=0.6
        ),
    )

    def cos_of(points: np.ndarray) -> np.ndarray:
        return np.abs(points[:, 2]) / np.linalg.norm(points, axis=1)  # normal (0,0,1), rays from the origin

    c_ideal, c_graze = cos_of(ideal.points), cos_of(graze.points)
    assert (c_ideal < 0.07).sum() > 100
    assert (c_graze < 0.07).sum() == 0
    mid = lambda c: ((c > 0.1) & (c < 0.2)).sum()  # noqa: E731
    assert 0.2 < mid(c_graze) / mid(c_ideal) < 0.95  # a share lost between 0.07 and 0.25
    assert (c_graze > 0.3).sum() == (c_ideal > 0.3).sum()


def test_mixed_pixels_fall_between_the_surfaces() -> None:
    wall = _quad((0, 1.5, 0), 5.0, 1, 1)
    box = _box((-0.2, 0.9, -0.2), (0.2, 1.1, 0.2), 2)
    cfg = DepthCameraConfig.ideal(**SMALL, mixed_pixel_fraction=1.0)
    view = render_depth_view([wall, box], FACING, cfg, seed=0)
    between = (view.points[:, 1] > 0.91) & (view.points[:, 1] < 1.49)
    assert between.sum() > 20  # every edge pixel of the front face or the wall moved between them
    clean = render_depth_view([wall, box], FACING, DepthCameraConfig.ideal(**SMALL))
    assert ((clean.points[:, 1] > 0.91) & (clean.points[:, 1] < 1.49)).sum() == 0


def test_speckle_holes_and_glass_drop_returns() -> None:
    wall = _quad((0, 1.0, 0), 5.0, 1, 1)
    n_all = 160 * 90
    speckle = render_depth_view([wall], FACING, DepthCameraConfig.ideal(**SMALL, speckle_dropout=0.1), seed=0)
    assert 0.08 < 1 - len(speckle.points) / n_all < 0.12
    holes = render_depth_view([wall], FACING, DepthCameraConfig.ideal(**SMALL, n_holes=(3, 3)), seed=0)
    assert 0 < n_all - len(holes.points) < 0.05 * n_all
    glass = LabelledMesh(wall.vertices, wall.triangles, 1, dropout=0.9)
    seen = render_depth_view([glass], FACING, DepthCameraConfig.ideal(**SMALL), seed=0)
    assert 0.05 < len(seen.points) / n_all < 0.15


def test_crop_keeps_the_box() -> None:
    view = render_depth_view([_quad((0, 1.0, 0), 5.0, 1, 1)], FACING, DepthCameraConfig.ideal(**SMALL))
    c = view.crop((-0.2, 0.0, -0.1), (0.2, 2.0, 0.1))
    assert 0 < len(c.points) < len(view.points)
    assert np.all(np.abs(c.points[:, 0]) <= 0.2) and len(c.labels) == len(c.pixels) == len(c.points)


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="no meshes"):
        render_depth_view([], FACING)
    with pytest.raises(ValueError, match="must both be"):
        LabelledMesh(np.zeros((3, 2)), np.zeros((1, 3), int), 1)
    with pytest.raises(ValueError, match="outside"):
        LabelledMesh(np.zeros((3, 3)), np.array([[0, 1, 5]]), 1)
    with pytest.raises(ValueError, match="parallel"):
        SensorPose((0, 0, 0), (0, 0, 1)).rotation()
    with pytest.raises(ValueError, match="share"):
        DepthCameraConfig(speckle_dropout=1.5)
