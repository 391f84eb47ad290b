"""The scene answer carries what an executor needs (service.execution): per trajectory the transform that mapped
its waypoints, the fit score of the library part on the observed segment, the approach direction; ``refine``
(request option, server default DME_REFINE), the client's ``min_fitness`` refusal, and DME_FIT_GRASP (each
trajectory fitted to the segment: the library's own where nothing applies, a turn about the segment frame's z).

pytest tests/service/test_scene_execution.py
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from dme_client import DMEClient, PoorFitError, ValidationError
from scipy.spatial.transform import Rotation

from dme.data.types import Trajectory
from dme.geometry.grasp_fit import turn_phase
from dme.segmentation.toy import toy_scene
from dme.trajectory import transform
from index_builder.testing import LINEAR_LOADER
from service.testing import serve_in_subprocess

GRIP = {"open": 0, "closed": 1, "holding": 2}


@pytest.fixture(scope="module")
def scene():  # type: ignore[no-untyped-def]
    return toy_scene("box_lever_handle", n_points=20_000, seed=0)


@pytest.fixture(scope="module")
def icp_server(artifacts: dict[str, Path]) -> Iterator[str]:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_REFINE": "icp", "DME_BATCH_MAX_DELAY_MS": "5"}
    with serve_in_subprocess(artifacts["a"], env, log_path=artifacts["root"] / "server-icp.log") as url:
        yield url


@pytest.fixture(scope="module")
def fit_server(artifacts: dict[str, Path]) -> Iterator[str]:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_FIT_GRASP": "1", "DME_TOP_K_CAP": "24"}
    with serve_in_subprocess(artifacts["a"], env, log_path=artifacts["root"] / "server-fit.log") as url:
        yield url


def _part(hit) -> Trajectory:  # type: ignore[no-untyped-def]
    wp = hit.waypoints_part
    return Trajectory(np.array([GRIP[g] for g in wp.gripper], np.int8), wp.positions, wp.orientations)


def _check_hit(hit, seg_frame: np.ndarray, method: str) -> None:  # type: ignore[no-untyped-def]
    assert hit.transform is not None and hit.transform.shape == (4, 4)
    expect = transform(_part(hit), hit.transform)  # the waypoints were mapped with the transform reported
    np.testing.assert_allclose(hit.waypoints_scene.positions, expect.positions, atol=1e-9)
    assert hit.fit is not None and hit.fit.method == method
    assert 0.0 <= hit.fit.fitness <= 1.0 and hit.fit.rmse >= 0.0
    if not hit.fit.refined:
        np.testing.assert_allclose(hit.transform, seg_frame, atol=1e-12)
        assert hit.fit.reason
    a = hit.approach
    assert a is not None and abs(np.linalg.norm(a) - 1.0) < 1e-5
    # the tool's x axis at the first closing waypoint of the scene trajectory
    closing = [i for i, g in enumerate(hit.waypoints_scene.gripper) if g != "open"]
    x = Rotation.from_quat(hit.waypoints_scene.orientations[closing[0] if closing else 0]).as_matrix()[:, 0]
    np.testing.assert_allclose(a, x, atol=1e-5)


def test_default_answer_scores_the_segment_frame(server: str, scene) -> None:  # type: ignore[no-untyped-def]
    with DMEClient(server, timeout=120) as c:
        r = c.infer(scene.points, "Pull the handle", k=3, sensor_origin=scene.sensor_origin.tolist())
    assert r.refine == "none"
    step = r.steps[0]
    for hit in step.trajectories:
        _check_hit(hit, step.segment.frame, "none")
        assert not hit.fit.refined


def test_refine_icp_on_request_and_as_server_default(server: str, icp_server: str, scene) -> None:  # type: ignore[no-untyped-def]
    kw = {"k": 3, "sensor_origin": scene.sensor_origin.tolist()}
    with DMEClient(server, timeout=120) as c:
        asked = c.infer(scene.points, "Pull the handle", refine="icp", **kw)
    with DMEClient(icp_server, timeout=120) as c:
        default = c.infer(scene.points, "Pull the handle", **kw)
        told_none = c.infer(scene.points, "Pull the handle", refine="none", **kw)
    assert asked.refine == default.refine == "icp" and told_none.refine == "none"
    for r in (asked, default):
        step = r.steps[0]
        for hit in step.trajectories:
            _check_hit(hit, step.segment.frame, "icp")
            assert hit.fit.fitness >= hit.fit.initial_fitness - 0.02 - 1e-9  # never accepted when worse
    for a, b in zip(asked.steps[0].trajectories, default.steps[0].trajectories, strict=True):
        np.testing.assert_allclose(a.transform, b.transform)
    assert all(h.fit.method == "none" for h in told_none.steps[0].trajectories)


def test_unknown_refine_is_422(server: str, scene) -> None:  # type: ignore[no-untyped-def]
    with DMEClient(server, timeout=60, retries=0) as c, pytest.raises(ValidationError, match="refine"):
        c.infer(scene.points, "Pull the handle", refine="magic")


def test_client_refuses_a_poor_fit(server: str, scene) -> None:  # type: ignore[no-untyped-def]
    with DMEClient(server, timeout=120) as c:
        ok = c.infer(scene.points, "Pull the handle", min_fitness=0.0)
        best = ok.steps[0].best.fit.fitness
        with pytest.raises(PoorFitError, match="poor fit: step 0") as err:
            c.infer(scene.points, "Pull the handle", min_fitness=best + 1e-3)
    assert err.value.fitness == pytest.approx(best) and err.value.result.steps[0].best.fit is not None


def test_refine_in_a_json_body(server: str, scene) -> None:  # type: ignore[no-untyped-def]
    import httpx

    body = {"points": scene.points.tolist(), "instruction": "Pull the handle", "refine": "icp"}
    body["sensor_origin"] = scene.sensor_origin.tolist()
    r = httpx.post(f"{server}/v1/infer", json=body, timeout=120)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["refine"] == "icp" and doc["steps"][0]["trajectories"][0]["fit"]["method"] == "icp"
    assert "refine" in doc["timings_ms"]
    bad = httpx.post(f"{server}/v1/infer", json={**body, "refine": "rigid"}, timeout=60)
    assert bad.status_code == 422 and "refine" in bad.json()["detail"]


def _library(c: DMEClient, trajectory_id: int) -> Trajectory:
    wp = c.trajectory(trajectory_id).waypoints
    return Trajectory(np.array([GRIP[g] for g in wp.gripper], np.int8), wp.positions, wp.orientations)


def test_fit_grasp_turns_about_the_segment_axis(server: str, fit_server: str, scene) -> None:  # type: ignore[no-untyped-def]
    kw = {"sensor_origin": scene.sensor_origin.tolist()}
    with DMEClient(fit_server, timeout=120) as c:
        r = c.infer(scene.points, "Turn the knob", k=24, **kw)  # the tiny library: 24 trajectories, 4 of them turns
        library = {h.id: _library(c, h.id) for h in r.steps[0].trajectories}
    with DMEClient(server, timeout=120) as c:
        off = c.infer(scene.points, "Turn the knob", k=3, **kw)
    assert r.fit_grasp and not off.fit_grasp
    assert all(h.grasp_fit is None for h in off.steps[0].trajectories)
    step = r.steps[0]
    assert len(step.trajectories) == 24
    turns = 0
    for hit in step.trajectories:
        _check_hit(hit, step.segment.frame, "none")  # waypoints_scene = transform · waypoints_part, still
        lib, got = library[hit.id], _part(hit)
        phase = turn_phase(lib)
        assert hit.grasp_fit is not None and hit.grasp_fit.turn_aligned == (phase is not None)
        if not hit.grasp_fit.turn_aligned and hit.grasp_fit.lowered_m == 0:
            np.testing.assert_allclose(got.positions, lib.positions, atol=1e-9)  # the library's own
            continue
        turns += 1
        i0, i1 = phase
        rot = Rotation.from_quat(got.orientations)
        for k in range(i0, i1 + 1):  # held: a rotation about the part's z since the phase began, nothing else
            assert np.linalg.norm((rot[k] * rot[i0].inv()).as_rotvec()[:2]) < 1e-6
        np.testing.assert_allclose(got.positions[:i0, 2] - lib.positions[:i0, 2], -hit.grasp_fit.lowered_m, atol=1e-9)
    assert turns == 4
