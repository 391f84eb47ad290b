"""Every read and inference endpoint through the real client against a real uvicorn process.

pytest tests/service
"""

from __future__ import annotations

from pathlib import Path

import httpx
import numpy as np
import pytest
from dme_client import DMEClient, NotFoundError

from dme.data.types import Trajectory
from dme.geometry.pointcloud_io import pcd_bytes, ply_bytes
from dme.trajectory import transform
from index_builder.artifact import load_artifact
from index_builder.inputs import part_inputs
from index_builder.testing import load_linear_model, tiny_dataset


def part_cloud(seed: int = 0, n: int = 300) -> np.ndarray:
    return (np.random.default_rng(seed).normal(scale=0.03, size=(n, 3))).astype(np.float32)


def reference_top(artifacts: dict[str, Path], pts: np.ndarray, text: str, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The brute-force answer computed here, without the service."""
    from dme.language import tokenize

    art = load_artifact(artifacts["a"], load_linear_model)
    pc, bow = part_inputs(art.model, pts, tokenize(text))
    q = art.model.embed_pairs(pc[None], bow[None])[0]
    s = art.library.embeddings @ q
    order = np.argsort(-s, kind="stable")[:k]
    return art.library.ids[order], s[order]


def test_health_ready_index(server: str, artifacts: dict[str, Path]) -> None:
    with DMEClient(server) as c:
        assert c.health()
        assert c.ready()
        info = c.index()
    m = load_artifact(artifacts["a"], load_linear_model).manifest
    assert info.artifact_version == m["artifact_version"]
    assert info.counts["trajectories"] == 24
    assert info.index["kind"] == "flat"
    assert info.segments is True


@pytest.mark.parametrize("payload", ["numpy", "npy", "ply", "pcd", "xyz", "json"])
def test_infer_part_matches_brute_force_for_every_payload(
    server: str, artifacts: dict[str, Path], tmp_path: Path, payload: str
) -> None:
    pts = part_cloud(1)
    text = "Pull the handle"
    ids, scores = reference_top(artifacts, pts, text, 3)
    with DMEClient(server) as c:
        if payload == "numpy":
            r = c.infer_part(pts, text, k=3)
        elif payload == "json":
            doc = httpx.post(server + "/v1/infer/part", json={"points": pts.tolist(), "instruction": text, "k": 3})
            assert doc.status_code == 200, doc.text
            from dme_client import PartResult

            r = PartResult.from_json(doc.json())
        else:
            path = tmp_path / f"part.{payload}"
            if payload == "npy":
                np.save(path, pts)
            elif payload == "ply":
                path.write_bytes(ply_bytes(pts))
            elif payload == "pcd":
                path.write_bytes(pcd_bytes(pts))
            else:
                np.savetxt(path, pts, fmt="%.9g")
            r = c.infer_part(path, text, k=3)
    assert [t.id for t in r.trajectories] == ids.tolist()
    np.testing.assert_allclose([t.score for t in r.trajectories], scores, rtol=1e-4, atol=1e-6)
    assert r.confidence.gap == pytest.approx(scores[0] - scores[1], abs=1e-5)
    assert set(r.timings_ms) >= {"parse", "inputs", "embed_search", "total"}
    assert all(len(t.waypoints_part) == 15 for t in r.trajectories)


def test_infer_part_scene_frame_is_the_transformed_part_frame(server: str) -> None:
    from dme.trajectory import matrix_to_quat  # noqa: F401  (the same conventions as the core)

    c_ = np.cos(0.3)
    s_ = np.sin(0.3)
    T = np.array([[c_, -s_, 0, 0.5], [s_, c_, 0, -0.2], [0, 0, 1, 0.9], [0, 0, 0, 1]])
    with DMEClient(server) as c:
        r = c.infer_part(part_cloud(2), "turn the knob", k=2, frame=T)
    np.testing.assert_allclose(r.transform, T, atol=1e-12)
    for hit in r.trajectories:
        wp = hit.waypoints_part
        grip = np.array([{"open": 0, "closed": 1, "holding": 2}[g] for g in wp.gripper], np.int8)
        expect = transform(Trajectory(grip, wp.positions, wp.orientations), T)
        np.testing.assert_allclose(hit.waypoints_scene.positions, expect.positions, atol=1e-9)
        np.testing.assert_allclose(
            np.abs(np.sum(hit.waypoints_scene.orientations * expect.orientations, 1)), 1, atol=1e-9
        )
        assert hit.waypoints_scene.gripper == wp.gripper


def test_trajectory_by_id_returns_the_library_demo(server: str) -> None:
    ds = tiny_dataset(seed=0)
    crowd = [d for d in ds.demos if not d.expert]
    with DMEClient(server) as c:
        t = c.trajectory(5)
        with pytest.raises(NotFoundError, match="no trajectory with id 999"):
            c.trajectory(999)
    assert t.demo_id == crowd[5].demo_id
    np.testing.assert_allclose(t.raw_waypoints.positions, crowd[5].trajectory.positions, atol=1e-12)
    assert len(t.waypoints) == 15


def test_default_k_is_one_and_metrics_are_exposed(server: str) -> None:
    with DMEClient(server) as c:
        r = c.infer_part(part_cloud(3), "push the button")
        text = c.metrics()
    assert len(r.trajectories) == 1
    assert 'dme_stage_seconds_count{stage="embed_search"}' in text
    assert "dme_batch_size_count" in text
    assert "dme_library_size 24.0" in text
    assert 'dme_requests_total{route="/v1/infer/part",status="200"}' in text


def test_openapi_has_stable_operation_ids(server: str) -> None:
    spec = httpx.get(server + "/openapi.json").json()
    ops = {op["operationId"] for path in spec["paths"].values() for op in path.values()}
    assert ops >= {
        "infer_part", "infer_scene", "get_trajectory", "get_index", "healthz", "readyz", "metrics", "admin_reload"
    }  # fmt: skip
    body = spec["paths"]["/v1/infer/part"]["post"]["requestBody"]["content"]
    assert {"application/json", "application/octet-stream", "model/ply", "application/x-npy"} <= set(body)
