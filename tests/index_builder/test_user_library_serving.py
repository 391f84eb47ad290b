"""End to end: the hand-written user library → ``dme build-index --library`` (its function) → a served artifact
→ a part query answered from it, and the raw demonstration read back as the user wrote it.

    pytest tests/index_builder/test_user_library_serving.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from index_builder.testing import LINEAR_LOADER, LinearModel, load_linear_model
from index_builder.user_library import build_from_library
from service.testing import REPO, serve_in_subprocess

if str(REPO / "clients") not in sys.path:
    sys.path.insert(0, str(REPO / "clients"))

from dme_client import DMEClient

LIB = Path(__file__).resolve().parents[1] / "fixtures" / "user_library"


def test_query_answered_from_a_user_library(tmp_path: Path) -> None:
    ckpt = LinearModel(3).save(tmp_path / "ckpt")
    manifest = build_from_library(LIB, ckpt, tmp_path / "art", model_loader=load_linear_model)
    records = {}
    for line in (LIB / "demos.jsonl").read_text().splitlines():
        doc = json.loads(line)
        records[doc["id"]] = doc
    knob = np.load(LIB / "parts/knob.npy")
    with serve_in_subprocess(tmp_path / "art", {"DME_MODEL_LOADER": LINEAR_LOADER}) as url, DMEClient(url) as c:
        info = c.index()
        assert info.artifact_version == manifest["artifact_version"] and info.counts["trajectories"] == 4
        out = c.infer_part(knob, "turn the knob to high", k=4)
        assert out.artifact_version == manifest["artifact_version"]
        assert sorted(h.demo_id for h in out.trajectories) == sorted(records)
        assert all(len(h.waypoints_part.gripper) == 15 for h in out.trajectories)
        knob_hit = next(h for h in out.trajectories if h.demo_id == "knob-turn-1")
        assert knob_hit.source.object_id == "stove" and knob_hit.source.part_name == "knob"
        raw = c.trajectory(knob_hit.id).raw_waypoints
        wps = records["knob-turn-1"]["trajectory"]["waypoints"]
        assert list(raw.gripper) == [w["gripper"] for w in wps]
        assert np.allclose(raw.positions, [w["position"] for w in wps])
        assert np.allclose(raw.orientations, [w["orientation"] for w in wps], atol=1e-6)
        # the pantry demo was written in the scene frame: served in its part frame (4.5 cm out of the door)
        pantry = next(h for h in out.trajectories if h.demo_id == "pantry-open-1")
        assert np.allclose(c.trajectory(pantry.id).raw_waypoints.positions[1], [0.0, 0.0, 0.045], atol=1e-6)
