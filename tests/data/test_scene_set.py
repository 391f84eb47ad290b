"""The scene-set format: a round trip keeps every array and record; broken sets are refused with a message."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dme.data.scene_set import (
    FORMAT,
    LabelledScene,
    SceneInstruction,
    ScenePart,
    load_scene_set,
    save_scene_set,
)


def _scene(sid: str, split: str = "val") -> LabelledScene:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3)).astype(np.float32)
    labels = np.zeros(500, np.int16)
    labels[:200] = 1
    return LabelledScene(
        id=sid,
        object="box",
        split=split,
        points=pts,
        labels=labels,
        sensor_origin=np.array([0.0, -1.0, 0.5]),
        parts=[ScenePart(1, "drawer", "drawer", 200)],
        instructions=[SceneInstruction("open the drawer", 1, "pull")],
        joint_state={"slide": 0.05},
    )


def test_round_trip(tmp_path: Path) -> None:
    a, b = _scene("a"), _scene("b", "test")
    save_scene_set(tmp_path, [a, b], seed=3, source="unit test")
    manifest = json.loads((tmp_path / "scenes.json").read_text())
    assert manifest["format"] == FORMAT and manifest["seed"] == 3
    out = load_scene_set(tmp_path)
    assert [s.id for s in out] == ["a", "b"]
    np.testing.assert_array_equal(out[0].points, a.points)
    np.testing.assert_array_equal(out[0].labels, a.labels)
    assert out[0].instructions == a.instructions and out[0].parts == a.parts
    assert out[0].joint_state == {"slide": 0.05}
    assert out[0].mask(1).sum() == 200
    assert [s.id for s in load_scene_set(tmp_path, split="test")] == ["b"]


def test_refuses_broken_sets(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="dme build-scenes"):
        load_scene_set(tmp_path)
    bad = _scene("a")
    bad.instructions = [SceneInstruction("open it", 7, "pull")]
    with pytest.raises(ValueError, match="unknown part 7"):
        save_scene_set(tmp_path, [bad], seed=0, source="x")
    bad.instructions = [SceneInstruction("open it", 1, "wiggle")]
    with pytest.raises(ValueError, match="motion 'wiggle'"):
        save_scene_set(tmp_path, [bad], seed=0, source="x")
    (tmp_path / "scenes.json").write_text(json.dumps({"format": "other", "scenes": []}))
    with pytest.raises(ValueError, match="expected 'dme-scene-set/1'"):
        load_scene_set(tmp_path)
