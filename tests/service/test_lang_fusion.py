"""``lang_fusion`` on the service: a request's weight or the server's DME_LANG_FUSION, the fused order of
index_builder.language_fusion, the weight echoed, and bad weights refused with 422; DME_MOTION_INTENT likewise.

    pytest tests/service/test_lang_fusion.py
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from index_builder.language_fusion import fuse_retrieved
from index_builder.scene_path import retrieve_numpy
from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.main import create_app

PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype("<f4")
RAW = {"Content-Type": "application/octet-stream"}


def make_client(artifact: Path, **settings: object) -> TestClient:
    return TestClient(
        create_app(Settings(artifact=str(artifact), model_loader=LINEAR_LOADER, top_k_cap=100, **settings))
    )


@pytest.fixture(scope="module")
def client(artifacts: dict[str, Path]) -> Iterator[TestClient]:
    with make_client(artifacts["a"]) as c:
        yield c


def part(c: TestClient, **params: object) -> dict:
    r = c.post("/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "turn the knob", **params})
    assert r.status_code == 200, r.text
    return r.json()


def test_a_requests_weight_gives_the_fused_order(client: TestClient) -> None:
    art = client.app.state.runtime.holder.current  # type: ignore[attr-defined]
    n = len(art.library)
    plain = part(client, k=n)
    assert plain["lang_fusion"] == 0.0 and plain["fusion_language"] == "bow"
    ids = np.array([t["id"] for t in plain["trajectories"]])
    scores = np.array([t["score"] for t in plain["trajectories"]])
    want_s, want_i = fuse_retrieved(art, scores, ids, "turn the knob", 2.0, "bow")
    got = part(client, k=5, lang_fusion=2)
    assert got["lang_fusion"] == 2.0
    assert [t["id"] for t in got["trajectories"]] == want_i[:5].tolist()
    np.testing.assert_allclose([t["score"] for t in got["trajectories"]], want_s[:5], rtol=1e-5, atol=1e-6)
    strong = part(client, k=3, lang_fusion=16)
    assert [t["source"]["instruction"] for t in strong["trajectories"]] == ["turn the knob"] * 3


def test_json_body_and_the_scene_route(client: TestClient) -> None:
    from dme.segmentation.toy import toy_scene

    body = {"points": PTS.tolist(), "instruction": "turn the knob", "k": 2, "lang_fusion": 16}
    r = client.post("/v1/infer/part", json=body)
    assert r.status_code == 200 and r.json()["lang_fusion"] == 16.0
    assert {t["source"]["instruction"] for t in r.json()["trajectories"]} == {"turn the knob"}
    scene = toy_scene("box_lever_handle", n_points=20_000, seed=0)
    body = {"points": scene.points.tolist(), "instruction": "turn the knob", "k": 2, "lang_fusion": 16,
            "sensor_origin": scene.sensor_origin.tolist()}  # fmt: skip
    r = client.post("/v1/infer", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["lang_fusion"] == 16.0 and "fusion" in r.json()["timings_ms"]
    assert {t["source"]["instruction"] for t in r.json()["steps"][0]["trajectories"]} == {"turn the knob"}


@pytest.mark.parametrize("value", ["-1", "abc", "17", "nan", "inf"])
def test_bad_weights_are_422(client: TestClient, value: str) -> None:
    r = client.post(
        "/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "pull", "lang_fusion": value}
    )
    assert r.status_code == 422 and "lang_fusion" in r.json()["detail"]


def test_bad_weight_in_json_is_422(client: TestClient) -> None:
    for value in (True, "x", -0.5, [1]):
        r = client.post("/v1/infer/part", json={"points": PTS.tolist(), "instruction": "pull", "lang_fusion": value})
        assert r.status_code == 422 and "lang_fusion" in r.json()["detail"], (value, r.text)


def test_the_server_default_applies_unless_a_request_asks(artifacts: dict[str, Path]) -> None:
    with make_client(artifacts["a"], lang_fusion=16.0, fusion_language="bow") as c:
        got = part(c, k=3)
        assert got["lang_fusion"] == 16.0
        assert [t["source"]["instruction"] for t in got["trajectories"]] == ["turn the knob"] * 3
        assert part(c, k=3, lang_fusion=0)["lang_fusion"] == 0.0
    with pytest.raises(ValueError, match="lang_fusion"):
        Settings(artifact=str(artifacts["a"]), lang_fusion=-1.0)


def test_the_python_client_sends_the_weight(server: str) -> None:
    from dme_client import DMEClient

    with DMEClient(server) as c:  # a real uvicorn process serving the same artifact (tests/service/conftest.py)
        plain = c.infer_part(PTS, "turn the knob", k=3)
        fused = c.infer_part(PTS, "turn the knob", k=3, lang_fusion=16)
    assert [t.source.instruction for t in fused.trajectories] == ["turn the knob"] * 3
    assert [t.source.instruction for t in plain.trajectories] != ["turn the knob"] * 3


def test_minilm_fusion_matches_a_paraphrase_the_words_cannot(artifacts: dict[str, Path]) -> None:
    """With the sentence encoder (loaded beside the artifact at start-up) "rotate the dial" finds the "turn the
    knob" demos; its only word shared with the library ("the") is in every instruction, so bow cannot."""
    with make_client(artifacts["a"], lang_fusion=16.0, fusion_language="minilm") as c:
        got = part(c, k=3, instruction="rotate the dial")
        assert got["fusion_language"] == "minilm" and got["lang_fusion"] == 16.0
        assert [t["source"]["instruction"] for t in got["trajectories"]] == ["turn the knob"] * 3


def test_the_servers_motion_intent_gives_the_fused_order(artifacts: dict[str, Path]) -> None:
    """DME_MOTION_INTENT re-scores every request as index_builder.language_fusion does (with the request's fusion
    weight, here the server's 0), is echoed on both routes, and a negative weight is refused at start-up."""
    from dme.segmentation.toy import toy_scene

    with make_client(artifacts["a"], motion_intent=4.0) as c:
        art = c.app.state.runtime.holder.current  # type: ignore[attr-defined]
        got = part(c, k=5)
        assert got["motion_intent"] == 4.0 and got["lang_fusion"] == 0.0
        s, i = retrieve_numpy(art, PTS, "turn the knob", 5, motion_intent=4.0)  # the in-process scene path
        assert len(art.library) > 5
        assert [t["id"] for t in got["trajectories"]] == i.tolist()
        np.testing.assert_allclose([t["score"] for t in got["trajectories"]], s, rtol=1e-5, atol=1e-5)
        scene = toy_scene("box_lever_handle", n_points=20_000, seed=0)
        body = {"points": scene.points.tolist(), "instruction": "turn the knob", "k": 2,
                "sensor_origin": scene.sensor_origin.tolist()}  # fmt: skip
        r = c.post("/v1/infer", json=body)
        assert r.status_code == 200 and r.json()["motion_intent"] == 4.0 and "fusion" in r.json()["timings_ms"]
        off = part(c, k=5, motion_intent=0)  # a request's own weight wins, here: off
        assert off["motion_intent"] == 0.0 and "fusion" not in off["timings_ms"]
        _, i0 = retrieve_numpy(art, PTS, "turn the knob", 5)
        assert [t["id"] for t in off["trajectories"]] == i0.tolist()
        r = c.post("/v1/infer", json={**body, "motion_intent": 0})
        assert r.status_code == 200 and r.json()["motion_intent"] == 0.0
    with pytest.raises(ValueError, match="motion_intent"):
        Settings(artifact=str(artifacts["a"]), motion_intent=-1.0)


@pytest.mark.parametrize("value", ["-1", "abc", "17", "nan"])
def test_a_bad_motion_intent_is_a_422_that_says_what_to_send(client: TestClient, value: str) -> None:
    r = client.post(
        "/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "pull", "motion_intent": value}
    )
    assert r.status_code == 422 and "motion_intent" in r.json()["detail"] and "0..16" in r.json()["detail"]
    r = client.post("/v1/infer/part", json={"points": PTS.tolist(), "instruction": "pull", "motion_intent": True})
    assert r.status_code == 422 and "motion_intent" in r.json()["detail"]


def test_the_python_client_sends_the_motion_intent(server: str) -> None:
    from dme_client import DMEClient

    with DMEClient(server) as c:
        on = c.infer_part(PTS, "turn the knob", k=3, motion_intent=4)
        off = c.infer_part(PTS, "turn the knob", k=3)
    assert [t.id for t in on.trajectories] != [t.id for t in off.trajectories]
