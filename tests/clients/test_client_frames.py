"""dme-client sensor options against a real server: an optical-frame cloud with holes, frame_id echoed, waypoint
times parsed.

    pytest tests/clients/test_client_frames.py
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from dme_client import DMEClient, SensorOptions

from dme.segmentation.toy import toy_scene
from index_builder.testing import LINEAR_LOADER, build_tiny_artifact
from service.frames import R_ZUP_OPTICAL
from service.testing import serve_in_subprocess


@pytest.fixture(scope="module")
def url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    root = tmp_path_factory.mktemp("client-frames")
    build_tiny_artifact(root / "a", seed=0)
    with serve_in_subprocess(root / "a", {"DME_MODEL_LOADER": LINEAR_LOADER}, log_path=root / "server.log") as u:
        yield u


def test_optical_cloud_with_holes_through_the_client(url: str) -> None:
    scene = toy_scene("box_lever_handle", n_points=20_000, seed=0)
    R = R_ZUP_OPTICAL.T
    cloud = np.vstack([scene.points @ R.T, np.full((500, 3), np.nan, np.float32)])  # holes at the end
    with DMEClient(url, timeout=120) as c:
        ref = c.infer(scene.points, "Pull the handle", sensor_origin=scene.sensor_origin.tolist())
        got = c.infer(
            cloud, "Pull the handle", sensor_origin=(R @ scene.sensor_origin).tolist(),
            sensor=SensorOptions(frame_convention="optical", frame_id="camera_optical"),
        )  # fmt: skip
    assert got.frame_id == "camera_optical" and got.frame_convention == "optical" and ref.frame_id is None
    np.testing.assert_array_equal(got.steps[0].segment.point_indices, ref.steps[0].segment.point_indices)
    wp = got.steps[0].best.waypoints_scene
    np.testing.assert_allclose(wp.positions, ref.steps[0].best.waypoints_scene.positions @ R.T, atol=1e-6)
    assert wp.time_from_start is not None and wp.time_from_start[0] == 0.0 and np.all(np.diff(wp.time_from_start) >= 0)
