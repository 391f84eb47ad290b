"""``decode=mbr``: the answer's trajectories in ascending Bayes risk, the first being
:func:`dme.evaluation.decoding.mbr_pick` over the whole library's scores; 422 without a DTW-MT matrix.

    pytest tests/service/test_decoding.py
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from dme.evaluation.decoding import mbr_pick, mbr_weights
from index_builder.errors import ArtifactMismatchError
from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.decoding import check_decode
from service.main import create_app

PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype("<f4")
RAW = {"Content-Type": "application/octet-stream"}


@pytest.fixture(scope="module")
def client(artifacts: dict[str, Path]) -> Iterator[TestClient]:
    settings = Settings(artifact=str(artifacts["a"]), model_loader=LINEAR_LOADER, top_k_cap=100)
    with TestClient(create_app(settings)) as c:
        yield c


def part(c: TestClient, **params: object) -> dict:
    r = c.post(
        "/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "pull the handle", **params}
    )
    assert r.status_code == 200, r.text
    return r.json()


def test_mbr_orders_by_bayes_risk_and_picks_the_consensus(client: TestClient) -> None:
    art = client.app.state.runtime.holder.current  # type: ignore[attr-defined]
    n = len(art.library)
    full = part(client, k=n)  # argmax over the whole library: every score
    ids = np.array([t["id"] for t in full["trajectories"]])
    scores = np.array([t["score"] for t in full["trajectories"]])
    rows = np.array([art.library.row_of[int(i)] for i in ids])
    pool = art.dtw[np.ix_(rows, rows)].astype(np.float64)
    pick = ids[mbr_pick(scores[None, :], pool)[0]]
    risk = mbr_weights(scores[None, :], 0.25)[0] @ pool
    got = part(client, k=5, decode="mbr")
    assert got["decode"] == "mbr" and full["decode"] == "argmax"
    hits = got["trajectories"]
    assert len(hits) == 5 and hits[0]["id"] == pick
    np.testing.assert_allclose([h["risk"] for h in hits], np.sort(risk)[:5], rtol=1e-5)
    assert [h["id"] for h in hits] == [int(ids[j]) for j in np.argsort(risk, kind="stable")[:5]]
    assert got["confidence"] == full["confidence"]  # the similarity gap, whichever decoding


def test_mbr_on_the_scene_route_and_json(client: TestClient) -> None:
    from dme.segmentation.toy import toy_scene

    scene = toy_scene("box_lever_handle", n_points=20_000, seed=0)
    body = {"points": scene.points.tolist(), "instruction": "Pull the handle", "decode": "mbr", "k": 2,
            "sensor_origin": scene.sensor_origin.tolist()}  # fmt: skip
    r = client.post("/v1/infer", json=body)
    assert r.status_code == 200, r.text
    hits = r.json()["steps"][0]["trajectories"]
    assert r.json()["decode"] == "mbr" and len(hits) == 2 and hits[0]["risk"] <= hits[1]["risk"]


def test_unknown_decode_and_artifact_without_matrix_are_422(client: TestClient) -> None:
    r = client.post("/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "pull", "decode": "x"})
    assert r.status_code == 422 and "decode" in r.json()["detail"]
    body = {"points": PTS.tolist(), "instruction": "pull"}  # JSON: the query is ignored, but not a forbidden value
    r = client.post("/v1/infer/part", json=body, params={"decode": ""})
    assert r.status_code == 422 and "decode" in r.json()["detail"]
    assert client.post("/v1/infer/part", json=body, params={"decode": "mbr"}).json()["decode"] == "argmax"
    art = client.app.state.runtime.holder.current  # type: ignore[attr-defined]
    check_decode(art, "mbr")
    with pytest.raises(ArtifactMismatchError, match="no library DTW-MT matrix"):
        check_decode(dataclasses.replace(art, dtw=None), "mbr")
    check_decode(dataclasses.replace(art, dtw=None), "argmax")


def test_server_default_decode(artifacts: dict[str, Path], tmp_path: Path) -> None:
    """DME_DECODE=mbr: a request that does not ask gets mbr, one that asks for argmax gets argmax; an artifact
    without the DTW-MT matrix is refused (not ready, the reason in /readyz) instead of failing every request."""
    settings = Settings(artifact=str(artifacts["a"]), model_loader=LINEAR_LOADER, decode="mbr")
    with TestClient(create_app(settings)) as c:
        assert part(c)["decode"] == "mbr"
        assert part(c, decode="argmax")["decode"] == "argmax"
    bare = tmp_path / "bare"
    shutil.copytree(artifacts["a"], bare)
    (bare / "dtw_mt.npy").unlink()
    manifest = bare / "manifest.json"
    doc = json.loads(manifest.read_text())
    doc["files"].pop("dtw_mt.npy", None)
    manifest.write_text(json.dumps(doc))
    with TestClient(create_app(Settings(artifact=str(bare), model_loader=LINEAR_LOADER, decode="mbr"))) as c:
        r = c.get("/readyz")
        assert r.status_code == 503 and "DME_DECODE=mbr" in r.json()["detail"]
