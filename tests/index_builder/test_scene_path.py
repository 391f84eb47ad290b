"""The HTTP-free scene path the service and ``dme evaluate-scenes`` share.

pytest tests/index_builder/test_scene_path.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dme.language import tokenize
from dme.segmentation.toy import toy_scene
from index_builder import scene_path
from index_builder.artifact import load_artifact
from index_builder.inputs import part_inputs
from index_builder.testing import build_tiny_artifact, load_linear_model


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("scene-path")
    build_tiny_artifact(root / "with")
    build_tiny_artifact(root / "without", segments=False)
    scene = toy_scene("box_lever_handle", n_points=20_000, seed=0)
    cands = scene_path.segment(scene.points, scene.sensor_origin)
    return {
        "with": load_artifact(root / "with", load_linear_model),
        "without": load_artifact(root / "without", load_linear_model),
        "scene": scene,
        "cands": cands,
        "root": Path(root),
    }


def test_choose_and_retrieve(setup) -> None:  # type: ignore[no-untyped-def]
    art, scene, cands = setup["with"], setup["scene"], setup["cands"]
    assert cands
    steps = ["Pull the handle", "Push the lever down"]
    picks = scene_path.choose(art, cands, scene.points, scene.sensor_origin, steps)
    assert len(picks) == 2 and all(c in cands and 0.0 <= s <= 1.0 for c, s in picks)
    cand = picks[0][0]
    part_pts, others, origin_part = scene_path.part_frame_inputs(cand, scene.points, scene.sensor_origin)
    assert len(part_pts) == len(cand) and len(others) == len(scene.points) - len(cand)
    # the sensor origin in the part frame maps back to the scene's
    T = cand.frame
    np.testing.assert_allclose(T[:3, :3] @ origin_part + T[:3, 3], scene.sensor_origin, atol=1e-5)
    scores, ids = scene_path.retrieve_numpy(art, part_pts, steps[0], 1, others, origin_part)
    assert len(ids) == scene_path.search_k(art, 1) == 2  # at least 2, for the confidence gap
    assert scores[0] >= scores[1]
    pc, bow = part_inputs(art.model, part_pts, tokenize(steps[0]), others, origin_part)
    q = art.model.embed_pairs(pc[None], bow[None])
    best = np.argmax(art.library.embeddings @ q[0])
    assert int(ids[0]) == int(art.library.ids[best])


def test_without_segment_database_is_refused(setup) -> None:  # type: ignore[no-untyped-def]
    scene = setup["scene"]
    with pytest.raises(scene_path.NoSegmentDatabaseError, match="no segment database"):
        scene_path.choose(setup["without"], setup["cands"], scene.points, scene.sensor_origin, ["Pull the handle"])


def test_segmentation_follows_the_segment_database(setup) -> None:  # type: ignore[no-untyped-def]
    """An artifact whose database was built with another segmentation segments scenes with that one."""
    from dataclasses import replace

    from dme.segmentation.candidates import SegmentationConfig, generate_candidates
    from dme.segmentation.segment_database import SegmentDatabase

    art, scene = setup["with"], setup["scene"]
    plain = scene_path.segment(scene.points, scene.sensor_origin, artifact=art)
    assert [len(c) for c in plain] == [len(c) for c in setup["cands"]]  # the default segmentation
    other = replace(SegmentationConfig(), voxel_size=0.006, panels=True)
    path = setup["root"] / "segments-other.npz"
    replace(art.segments, segmentation=other).save(path)
    db = SegmentDatabase.load(path)
    assert db.segmentation == other
    got = scene_path.segment(scene.points, scene.sensor_origin, artifact=replace(art, segments=db))
    want = generate_candidates(
        scene.points, scene.sensor_origin, replace(other, threads=1, max_points=len(scene.points))
    )
    assert [len(c) for c in got] == [len(c) for c in want.candidates]
    assert [len(c) for c in got] != [len(c) for c in plain]
