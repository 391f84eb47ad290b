"""``dme example-scene`` writes a readable household-world depth view with its sensor origin and instructions,
and the README's scene example quotes what the command prints."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from dme.cli import main
from dme.geometry.pointcloud_io import load_point_cloud

README = Path(__file__).resolve().parents[2] / "README.md"


def test_writes_a_scene_and_its_instructions(tmp_path: Path, capsys) -> None:
    out = tmp_path / "scene.ply"
    assert main(["example-scene", "--out", str(out), "--seed", "0"]) == 0
    doc = json.loads(capsys.readouterr().out)
    cloud = load_point_cloud(out.read_bytes(), "ply")
    points = np.asarray(getattr(cloud, "points", cloud))
    assert points.shape == (doc["points"], 3) and np.isfinite(points).all()
    assert doc["instructions"] and doc["parts"]
    # the scene is in metres with the sensor outside the cloud's box (a view from a distance)
    lo, hi = points.min(0), points.max(0)
    assert 0.2 < float(np.max(hi - lo)) < 5.0
    assert np.any((np.asarray(doc["sensor_origin"]) < lo) | (np.asarray(doc["sensor_origin"]) > hi))

    readme = README.read_text()
    assert "dme example-scene --out scene.ply --seed 0" in readme
    quoted = re.search(r"sensor_origin=([-\d.]+),([-\d.]+),([-\d.]+)", readme)
    assert quoted is not None
    assert [float(v) for v in quoted.groups()] == doc["sensor_origin"]
    assert any(t.rstrip(".") in readme for t in doc["instructions"])
