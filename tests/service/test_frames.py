"""Sensor frames and conventions on the scene route: an optical-frame cloud, a cloud with T_world_sensor or an
``up`` vector gives the answer of the same z-up cloud, mapped back into the request's frame; NaN holes are
dropped with the segment indices in the request's row order; frame_id is echoed; waypoints carry
time_from_start under the constant-speed model.

    pytest tests/service/test_frames.py
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from dme.data.types import Trajectory
from dme.segmentation.toy import toy_scene
from index_builder.errors import BadInputError
from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.frames import R_ZUP_OPTICAL, SpeedModel, rotation_up, sensor_frame, time_from_start
from service.main import create_app

RAW = {"Content-Type": "application/octet-stream"}


@pytest.fixture(scope="module")
def client(artifacts: dict[str, Path]) -> Iterator[TestClient]:
    settings = Settings(artifact=str(artifacts["a"]), model_loader=LINEAR_LOADER, waypoint_speed_m_s=0.2)
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(scope="module")
def scene():  # type: ignore[no-untyped-def]
    return toy_scene("box_lever_handle", n_points=20_000, seed=0)


def post(c: TestClient, pts: np.ndarray, **params: Any) -> dict[str, Any]:
    q = {"instruction": "Pull the handle", "k": 2, **params}
    r = c.post("/v1/infer", content=np.ascontiguousarray(pts, "<f4").tobytes(), headers=RAW, params=q)
    assert r.status_code == 200, r.text
    return r.json()


def csv(a: np.ndarray) -> str:
    return ",".join(repr(float(v)) for v in np.asarray(a).reshape(-1))


def positions(doc: dict[str, Any]) -> np.ndarray:
    return np.array([[w["position"] for w in t["waypoints_scene"]] for t in doc["steps"][0]["trajectories"]])


def test_optical_frame_answer_is_the_z_up_answer_in_the_optical_frame(client: TestClient, scene) -> None:  # type: ignore[no-untyped-def]
    ref = post(client, scene.points, sensor_origin=csv(scene.sensor_origin), frame_id="map")
    R = R_ZUP_OPTICAL.T  # z-up → optical: exact (a signed permutation)
    opt = post(
        client, scene.points @ R.T, sensor_origin=csv(R @ scene.sensor_origin), frame_convention="optical",
        frame_id="camera_color_optical_frame",
    )  # fmt: skip
    assert ref["frame_id"] == "map" and opt["frame_id"] == "camera_color_optical_frame"
    assert opt["frame"]["convention"] == "optical" and opt["frame"]["id"] == "camera_color_optical_frame"
    np.testing.assert_allclose(np.array(opt["frame"]["T_internal_request"])[:3, :3], R_ZUP_OPTICAL)
    a, b = ref["steps"][0], opt["steps"][0]
    assert a["segment"]["point_indices"] == b["segment"]["point_indices"]
    T = np.eye(4)
    T[:3, :3] = R
    np.testing.assert_allclose(np.array(b["transform"]), T @ np.array(a["transform"]), atol=1e-6)
    np.testing.assert_allclose(np.array(b["segment"]["frame"]), T @ np.array(a["segment"]["frame"]), atol=1e-6)
    np.testing.assert_allclose(positions(opt), positions(ref) @ R.T, atol=1e-6)
    pts = (scene.points @ R.T)[b["segment"]["point_indices"]]  # bbox: axis-aligned in the request's frame
    np.testing.assert_allclose(b["segment"]["bbox_min"], pts.min(0), atol=1e-6)
    np.testing.assert_allclose(b["segment"]["bbox_max"], pts.max(0), atol=1e-6)
    assert [t["id"] for t in a["trajectories"]] == [t["id"] for t in b["trajectories"]]


def test_t_world_sensor_and_up_vector(client: TestClient, scene) -> None:  # type: ignore[no-untyped-def]
    ref = post(client, scene.points, sensor_origin=csv(scene.sensor_origin))
    # a sensor 0.5 m left of and 1 m above the world origin, turned 90° about z: exact in float32
    T = np.array([[0.0, -1.0, 0.0, -0.5], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    inv = np.linalg.inv(T)
    pts_s = (scene.points.astype(np.float64) @ inv[:3, :3].T + inv[:3, 3]).astype(np.float32)
    origin_s = inv[:3, :3] @ scene.sensor_origin + inv[:3, 3]
    got = post(client, pts_s, sensor_origin=csv(origin_s), T_world_sensor=csv(T))
    a, b = ref["steps"][0], got["steps"][0]
    assert a["segment"]["point_indices"] == b["segment"]["point_indices"]
    np.testing.assert_allclose(np.array(b["transform"]), inv @ np.array(a["transform"]), atol=1e-5)
    np.testing.assert_allclose(positions(got), positions(ref) @ inv[:3, :3].T + inv[:3, 3], atol=1e-5)
    # an optical camera pitched 30° down, told by its up vector (world +z as the camera sees it, e.g. its IMU)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    W = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]]) @ R_ZUP_OPTICAL  # camera → z-up world
    up_cam = W.T @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(rotation_up(up_cam, "optical"), W, atol=1e-12)
    tilted = post(
        client, (scene.points.astype(np.float64) @ W).astype(np.float32), sensor_origin=csv(W.T @ scene.sensor_origin),
        frame_convention="optical", up=csv(up_cam),
    )  # fmt: skip
    assert tilted["steps"][0]["segment"]["point_indices"] == a["segment"]["point_indices"]
    T4 = np.eye(4)
    T4[:3, :3] = W.T
    np.testing.assert_allclose(np.array(tilted["steps"][0]["transform"]), T4 @ np.array(a["transform"]), atol=1e-5)


def test_nan_holes_are_dropped_and_indices_are_request_rows(client: TestClient, scene) -> None:  # type: ignore[no-untyped-def]
    ref = post(client, scene.points, sensor_origin=csv(scene.sensor_origin))
    rng = np.random.default_rng(0)
    n = len(scene.points) + 3000
    holes = np.sort(rng.choice(n, 3000, replace=False))
    rows = np.setdiff1d(np.arange(n), holes)
    organised = np.full((n, 3), np.nan, np.float32)
    organised[rows] = scene.points
    organised[holes[::7], 1] = np.inf
    got = post(client, organised, sensor_origin=csv(scene.sensor_origin))
    idx = np.array(got["steps"][0]["segment"]["point_indices"])
    np.testing.assert_array_equal(idx, rows[ref["steps"][0]["segment"]["point_indices"]])
    assert np.isfinite(organised[idx]).all()
    np.testing.assert_allclose(got["steps"][0]["segment"]["bbox_min"], organised[idx].min(0), atol=1e-6)


def test_waypoints_have_time_from_start(client: TestClient, scene) -> None:  # type: ignore[no-untyped-def]
    doc = post(client, scene.points, sensor_origin=csv(scene.sensor_origin))
    for hit in doc["steps"][0]["trajectories"]:
        t_scene = [w["time_from_start"] for w in hit["waypoints_scene"]]
        t_part = [w["time_from_start"] for w in hit["waypoints_part"]]
        assert t_scene == t_part and t_scene[0] == 0.0 and all(np.diff(t_scene) >= 0) and t_scene[-1] > 0
        pos = np.array([w["position"] for w in hit["waypoints_part"]])
        # at 0.2 m/s (the fixture's setting) no step is faster than the speed allows
        assert np.all(np.diff(t_part) >= np.linalg.norm(np.diff(pos, axis=0), axis=1) / 0.2 - 1e-5)


def test_time_from_start_model() -> None:
    grip = np.array([0, 0, 1, 1], np.int8)
    pos = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0, 0], [0.1, 0, 0]], float)
    q = np.array([[0, 0, 0, 1]] * 3 + [[0, 0, np.sin(0.25), np.cos(0.25)]], float)  # a 0.5 rad turn at the end
    t = time_from_start(Trajectory(grip, pos, q), SpeedModel(0.1, 0.5, 0.25))
    np.testing.assert_allclose(t, [0.0, 1.0, 1.25, 2.25])


def test_contradictory_or_unknown_frames_are_refused(client: TestClient, scene) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(BadInputError, match="not both"):
        sensor_frame("optical", np.eye(4), np.array([0.0, -1.0, 0.0]), None)
    for params, msg in [
        ({"frame_convention": "enu"}, "frame_convention"),
        ({"up": "0,0,0"}, "non-zero"),
        ({"T_world_sensor": csv(np.eye(4) * 2)}, "T_world_sensor"),
        ({"up": "0,0,1", "T_world_sensor": csv(np.eye(4))}, "not both"),
        ({"frame_id": "a\nb"}, "frame_id"),
    ]:
        q = {"instruction": "Pull the handle", **params}
        r = client.post("/v1/infer", content=scene.points[:2000].astype("<f4").tobytes(), headers=RAW, params=q)
        assert r.status_code == 422 and msg in r.json()["detail"], (params, r.text)
