"""The inference fast path (service.main.InferenceFastPath) answers like the router: other methods and paths
still reach the router, metrics keep the route label, repeated requests (cached trajectory records) give the same
document, and an unknown frame in the scene-frame cache is computed afresh.

pytest tests/service/test_fast_path.py
"""

from __future__ import annotations

import httpx
import numpy as np

from service.main import InferenceFastPath


def _post(url: str, path: str, pts: np.ndarray, **params: str) -> httpx.Response:
    body = np.ascontiguousarray(pts, "<f4").tobytes()
    headers = {"Content-Type": "application/octet-stream"}
    return httpx.post(url + path, content=body, params=params, headers=headers, timeout=30)


def _part(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0, 0.02, (300, 3)).astype(np.float32)


def test_the_fast_path_covers_both_inference_routes() -> None:
    assert set(InferenceFastPath.PATHS) == {"/v1/infer/part", "/v1/infer"}


def test_other_methods_and_paths_still_reach_the_router(server: str) -> None:
    assert httpx.get(server + "/v1/infer/part").status_code == 405
    assert httpx.put(server + "/v1/infer/part", content=b"x").status_code == 405
    r = _post(server, "/v1/infer/part/", _part(), instruction="pull the handle")
    assert r.status_code in (200, 307, 404)  # the router's trailing-slash behaviour, not the fast path's


def test_repeated_requests_give_the_same_document_and_count_under_the_route(server: str) -> None:
    ident = ",".join(map(str, np.eye(4).reshape(-1)))
    a = _post(server, "/v1/infer/part", _part(1), instruction="pull the handle", k="3").json()
    b = _post(server, "/v1/infer/part", _part(1), instruction="pull the handle", k="3").json()
    c = _post(server, "/v1/infer/part", _part(1), instruction="pull the handle", k="3", frame=ident).json()
    for doc in (a, b, c):
        doc.pop("timings_ms")
    assert a == b == c and len(a["trajectories"]) == 3
    rot = np.eye(4)
    rot[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    rot[:3, 3] = [0.5, 0.0, 1.0]
    d = _post(
        server,
        "/v1/infer/part",
        _part(1),
        instruction="pull the handle",
        k="3",
        frame=",".join(map(str, rot.reshape(-1))),
    ).json()
    for ta, td in zip(a["trajectories"], d["trajectories"], strict=True):
        assert ta["waypoints_part"] == td["waypoints_part"]
        p_part = np.array([w["position"] for w in td["waypoints_part"]])
        p_scene = np.array([w["position"] for w in td["waypoints_scene"]])
        np.testing.assert_allclose(p_scene, p_part @ rot[:3, :3].T + rot[:3, 3], atol=1e-9)
    metrics = httpx.get(server + "/metrics").text
    assert 'dme_requests_total{route="/v1/infer/part",status="200"}' in metrics
    assert 'dme_requests_total{route="/v1/infer/part",status="405"}' in metrics


def test_errors_come_from_the_apps_handlers(server: str) -> None:
    r = _post(server, "/v1/infer/part", _part(), instruction="   ")
    assert r.status_code == 422 and "instruction" in r.json()["detail"]
    r = httpx.post(server + "/v1/infer/part", content=b"\x00" * 10, headers={"Content-Type": "application/x-float32"})
    assert r.status_code in (400, 422) and isinstance(r.json()["detail"], str)
    r = httpx.post(server + "/v1/infer", content=b"{}", headers={"Content-Type": "application/weird"})
    assert r.status_code == 415
