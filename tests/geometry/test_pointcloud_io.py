"""Point-cloud IO: round trips, files written by Open3D, and one clear error per bad input."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from dme.geometry.pointcloud_io import (
    PointCloudError,
    detect_format,
    load_point_cloud,
    pcd_bytes,
    ply_bytes,
    save_pcd,
    save_ply,
    validate_point_cloud,
)

RNG = np.random.default_rng(0)
POINTS = RNG.normal(size=(500, 3)).astype(np.float32)
COLORS = (RNG.integers(0, 256, (500, 3)) / 255.0).astype(np.float32)


@pytest.mark.parametrize("writer", [ply_bytes, pcd_bytes])
@pytest.mark.parametrize("binary", [True, False])
@pytest.mark.parametrize("with_colors", [True, False])
def test_round_trip(writer, binary: bool, with_colors: bool) -> None:
    data = writer(POINTS, COLORS if with_colors else None, binary)
    cloud = load_point_cloud(data)
    np.testing.assert_array_equal(cloud.points, POINTS)
    if with_colors:
        assert cloud.colors is not None
        np.testing.assert_allclose(cloud.colors, COLORS, atol=1e-6)
    else:
        assert cloud.colors is None


@pytest.mark.parametrize("ext", ["ply", "pcd"])
@pytest.mark.parametrize("ascii_", [True, False])
def test_reads_open3d_files(tmp_path: Path, ext: str, ascii_: bool) -> None:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(POINTS.astype(np.float64)))
    pcd.colors = o3d.utility.Vector3dVector(COLORS.astype(np.float64))
    path = tmp_path / f"cloud.{ext}"
    assert o3d.io.write_point_cloud(str(path), pcd, write_ascii=ascii_)
    cloud = load_point_cloud(path)
    np.testing.assert_allclose(cloud.points, POINTS, atol=1e-5)  # Open3D's ascii PLY prints 6 decimals
    np.testing.assert_allclose(cloud.colors, COLORS, atol=1e-6)


@pytest.mark.parametrize("ext,saver", [("ply", save_ply), ("pcd", save_pcd)])
def test_open3d_reads_ours(tmp_path: Path, ext: str, saver) -> None:
    path = tmp_path / f"ours.{ext}"
    saver(path, POINTS, COLORS)
    back = o3d.io.read_point_cloud(str(path))
    np.testing.assert_allclose(np.asarray(back.points), POINTS, atol=1e-6)
    np.testing.assert_allclose(np.asarray(back.colors), COLORS, atol=1e-6)


def test_ply_double_and_extra_elements() -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
        "property double z\nproperty float intensity\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\n"
    )
    rec = np.array(
        [(0.1, 0.2, 0.3, 5.0), (1.0, 2.0, 3.0, 6.0)], dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("i", "<f4")]
    )
    data = header.encode() + rec.tobytes() + bytes([3]) + np.arange(3, dtype="<i4").tobytes()
    cloud = load_point_cloud(data)
    np.testing.assert_allclose(cloud.points, [[0.1, 0.2, 0.3], [1, 2, 3]], rtol=1e-6)


def test_xyz_npy_raw() -> None:
    text = b"# x y z\n0 0 0\n1,2,3\n0.5 0.5 0.5\n"
    np.testing.assert_array_equal(load_point_cloud(text).points, [[0, 0, 0], [1, 2, 3], [0.5, 0.5, 0.5]])
    buf = io.BytesIO()
    np.save(buf, POINTS)
    np.testing.assert_array_equal(load_point_cloud(buf.getvalue()).points, POINTS)
    np.testing.assert_array_equal(load_point_cloud(POINTS.astype("<f4").tobytes(), "raw").points, POINTS)
    assert detect_format(b"", "a.PLY") == "ply"


def _err(data: bytes, fmt: str | None = None, **kw) -> str:
    with pytest.raises(PointCloudError) as info:
        load_point_cloud(data, fmt, **kw)
    return str(info.value)


def test_bad_inputs_have_clear_errors() -> None:
    assert "empty" in _err(b"")
    assert "NaN" in _err(np.array([[0, 0, 0], [np.nan, 1, 2]], np.float32).tobytes(), "raw")
    assert "same position" in _err(np.ones((10, 3), np.float32).tobytes(), "raw")
    assert "limit of 100" in _err(POINTS.tobytes(), "raw", max_points=100)
    assert "limit of 100" in _err(ply_bytes(POINTS), max_points=100)  # refused from the header, before parsing
    assert "truncated" in _err(ply_bytes(POINTS)[:-5])
    assert "truncated" in _err(ply_bytes(POINTS, binary=False)[:-2000])
    assert "truncated" in _err(pcd_bytes(POINTS)[:-7])
    assert "truncated" in _err(pcd_bytes(POINTS, binary=False)[:-2000])
    assert "end_header" in _err(ply_bytes(POINTS)[:40])  # header cut off
    assert "malformed header" in _err(b"ply\nformat ascii 1.0\nelement vertex x\nend_header\n")
    assert "unknown keyword" in _err(b"ply\nformat ascii 1.0\nelemnt vertex 1\nend_header\n1 2 3\n")
    assert "'z'" in _err(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n"
    )
    assert "DATA" in _err(b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\n")
    assert "binary_compressed" in _err(b"VERSION 0.7\nFIELDS x y z\nPOINTS 1\nDATA binary_compressed\n....")
    assert "multiple of 12" in _err(b"\x00" * 13, "raw")
    assert "unknown point-cloud format" in _err(b"1 2 3", "obj")
    assert "x y z" in _err(b"1 2\n3 4\n")
    pickled = io.BytesIO()
    np.save(pickled, np.array([POINTS, "x"], dtype=object), allow_pickle=True)
    assert "pickled" in _err(pickled.getvalue())


def test_validate_point_cloud_shapes() -> None:
    with pytest.raises(PointCloudError, match="not N×3"):
        validate_point_cloud(np.zeros((4, 2)))
    with pytest.raises(PointCloudError, match="no points"):
        validate_point_cloud(np.zeros((0, 3)))
    with pytest.raises(PointCloudError, match="metres"):
        validate_point_cloud(np.array([[0, 0, 0], [5000.0, 0, 0]]))
    out = validate_point_cloud(POINTS.astype(np.float64))
    assert out.dtype == np.float32 and out.flags.c_contiguous


def test_drop_nonfinite() -> None:
    pts = POINTS.copy()
    pts[3] = np.nan
    cloud = load_point_cloud(pcd_bytes(pts, COLORS), drop_nonfinite=True)
    assert len(cloud) == len(POINTS) - 1 and cloud.colors is not None and cloud.colors.shape == (len(cloud), 3)
