"""dme.sim.http: the HTTP planner sends the episode's view and instruction to ``POST /v1/infer`` and executes the
scene-frame answer. A local stdlib server answers with the expert's own waypoints and the instructed part's points
as the segment, so the episode must succeed with segment IoU 1; a refused request is a "no plan" episode."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlparse

import numpy as np
import pytest

from dme.data.libero.assets import ensure_object
from dme.data.libero.scenes import BuildConfig, SceneBuilder
from dme.data.types import Gripper
from dme.sensing.depth_camera import DepthCameraConfig
from dme.sim.episode import SimScene, draw_episode, expert_plan, run
from dme.sim.http import http_planner

CACHE = Path(__file__).resolve().parents[2] / ".cache" / "dme" / "libero-assets"


@pytest.fixture(scope="module")
def sim() -> SimScene:
    ensure_object("short_cabinet", CACHE)
    builder = SceneBuilder(BuildConfig(camera=DepthCameraConfig(width=640, height=360)), cache=CACHE)
    return SimScene(builder, draw_episode(builder, "short_cabinet", 1, 0))


def _answer(sim: SimScene) -> dict[str, Any]:
    t = expert_plan(sim).trajectory
    assert t is not None
    wp = [
        {"gripper": Gripper(int(g)).label, "position": p.tolist(), "orientation": q.tolist()}
        for g, p, q in zip(t.gripper, t.positions, t.orientations, strict=True)
    ]
    idx = np.nonzero(sim.observe().labels == sim.label)[0].tolist()
    hit = {"id": 1, "score": 0.9, "demo_id": "d", "waypoints_scene": wp}
    return {"steps": [{"segment": {"point_indices": idx}, "trajectories": [hit]}]}


@pytest.fixture
def server(sim: SimScene) -> Iterator[tuple[str, dict[str, Any]]]:
    seen: dict[str, Any] = {"status": 200, "answer": _answer(sim)}

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:
            url = urlparse(self.path)
            body = self.rfile.read(int(self.headers["Content-Length"]))
            seen.update(path=url.path, params=parse_qs(url.query), n=len(body) // 12)
            out = json.dumps(seen["answer"] if seen["status"] == 200 else {"detail": "no candidates"}).encode()
            self.send_response(seen["status"])
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(out)))
            self.end_headers()
            self.wfile.write(out)

        def log_message(self, *a: Any) -> None:
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", seen
    finally:
        httpd.shutdown()
        httpd.server_close()


def test_http_planner_executes_the_scene_answer(sim: SimScene, server: tuple[str, dict[str, Any]]) -> None:
    url, seen = server
    rec = run(sim, http_planner(url), row="dme")
    assert seen["path"] == "/v1/infer" and seen["params"]["instruction"] == [sim.episode.text]
    assert seen["n"] == len(sim.observe().points) and "sensor_origin" in seen["params"]
    assert rec["segment_iou"] == 1.0
    assert rec["success"], rec


def test_the_icp_row_asks_for_refinement(sim: SimScene, server: tuple[str, dict[str, Any]]) -> None:
    url, seen = server
    run(sim, http_planner(url, refine="icp"), row="dme+icp")
    assert seen["params"]["refine"] == ["icp"]
    run(sim, http_planner(url), row="dme")
    assert "refine" not in seen["params"]  # the server's default


def test_a_refused_request_is_no_plan(sim: SimScene, server: tuple[str, dict[str, Any]]) -> None:
    url, seen = server
    seen["status"] = 422
    rec = run(sim, http_planner(url), row="dme")
    assert not rec["success"] and rec["failure_stage"] == "no plan" and "HTTP 422" in rec["plan"]["error"]
    rec = run(sim, http_planner("http://127.0.0.1:9", timeout_s=2.0), row="dme")  # nothing listens on port 9
    assert rec["failure_stage"] == "no plan" and "no answer" in rec["plan"]["error"]
