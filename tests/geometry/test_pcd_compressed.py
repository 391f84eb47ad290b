"""PCD ``DATA binary_compressed`` (LZF) read from files Open3D writes, and organised clouds with NaN holes read
with ``drop_nonfinite`` keeping each point's row in the file.

    pytest tests/geometry/test_pcd_compressed.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from dme.geometry.pointcloud_io import PointCloudError, load_point_cloud, lzf_decompress, pcd_bytes


def open3d_compressed(tmp_path: Path, pts: np.ndarray, colors: np.ndarray | None = None) -> bytes:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
    if colors is not None:
        pc.colors = o3d.utility.Vector3dVector(colors)
    path = tmp_path / "c.pcd"
    assert o3d.io.write_point_cloud(str(path), pc, write_ascii=False, compressed=True)
    data = path.read_bytes()
    assert b"DATA binary_compressed" in data[:400]
    return data


def test_open3d_compressed_pcd_reads_back_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(5000, 3)).astype(np.float32)
    pts[::5] = np.round(pts[::5], 1)  # repeated values: the LZF stream has back references
    colors = rng.uniform(size=(5000, 3))
    cloud = load_point_cloud(open3d_compressed(tmp_path, pts, colors), format="pcd")
    np.testing.assert_array_equal(cloud.points, pts)
    assert cloud.colors is not None and np.abs(cloud.colors - colors).max() <= 1 / 255 + 1e-6
    back = o3d.io.read_point_cloud(str(tmp_path / "c.pcd"))  # the reference reader agrees
    np.testing.assert_array_equal(np.asarray(back.points, np.float32), cloud.points)


def test_corrupt_or_truncated_compressed_pcd_is_refused(tmp_path: Path) -> None:
    data = open3d_compressed(tmp_path, np.random.default_rng(1).normal(size=(500, 3)))
    head = data.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n")
    with pytest.raises(PointCloudError, match="truncated"):
        load_point_cloud(data[: head + 40], format="pcd")
    bad = bytearray(data)
    bad[head + 8 :] = b"\xff" * (len(data) - head - 8)  # back references before the start of the output
    with pytest.raises(PointCloudError, match="does not decompress"):
        load_point_cloud(bytes(bad), format="pcd")


def test_lzf_literal_and_overlapping_reference() -> None:
    # literal "ab" (ctrl 1), then a reference of length 4 at distance 2 (ctrl (2 << 5) | 0, offset byte 1)
    assert lzf_decompress(b"\x01ab" + bytes([2 << 5, 1]), 6) == b"ababab"
    with pytest.raises(PointCloudError, match="decompress"):
        lzf_decompress(b"\x01ab", 5)


def test_organised_cloud_with_nan_holes_keeps_rows() -> None:
    pts = np.random.default_rng(2).normal(size=(12, 3)).astype(np.float32)
    pts[[0, 5, 6]] = np.nan
    pts[9, 2] = np.inf
    data = pcd_bytes(pts)
    with pytest.raises(PointCloudError, match="NaN or infinite"):
        load_point_cloud(data, format="pcd")
    cloud = load_point_cloud(data, format="pcd", drop_nonfinite=True)
    np.testing.assert_array_equal(cloud.rows, [1, 2, 3, 4, 7, 8, 10, 11])
    np.testing.assert_array_equal(cloud.points, pts[cloud.rows])
    assert load_point_cloud(pcd_bytes(pts[cloud.rows]), format="pcd", drop_nonfinite=True).rows is None
    with pytest.raises(PointCloudError, match="all 12 points"):
        load_point_cloud(pcd_bytes(np.full((12, 3), np.nan, np.float32)), format="pcd", drop_nonfinite=True)
