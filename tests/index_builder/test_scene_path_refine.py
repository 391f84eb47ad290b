"""index_builder.scene_path.refine_frame: none scores the candidate's frame, icp refines it, a library without part
points keeps the start with a NaN fit, an unknown method is refused."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dme.segmentation.toy import toy_scene
from index_builder import scene_path
from index_builder.artifact import load_artifact
from index_builder.testing import build_tiny_artifact, load_linear_model


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("art") / "tiny"
    build_tiny_artifact(out)
    art = load_artifact(out, load_linear_model)
    scene = toy_scene("box_lever_handle", n_points=20_000, seed=0)
    cands = scene_path.segment(scene.points, scene.sensor_origin, artifact=art)
    return art, cands[0], scene.points


def test_none_and_icp(setup) -> None:  # type: ignore[no-untyped-def]
    art, cand, points = setup
    none = scene_path.refine_frame(art, 0, cand, points, "none")
    assert none.method == "none" and not none.refined and np.array_equal(none.transform, cand.frame)
    assert 0.0 <= none.fitness <= 1.0
    icp = scene_path.refine_frame(art, 0, cand, points, "icp")
    assert icp.method == "icp" and icp.initial_fitness == pytest.approx(none.fitness)
    assert icp.refined or np.array_equal(icp.transform, cand.frame)


def test_library_without_part_points_and_unknown_method(setup) -> None:  # type: ignore[no-untyped-def]
    art, cand, points = setup
    lib = replace(art.library, part_offsets=None, part_points=None, part_of_row=None)
    old = replace(art, library=lib)
    reg = scene_path.refine_frame(old, 0, cand, points, "icp")
    assert not reg.refined and math.isnan(reg.fitness) and "no part points" in reg.reason
    assert np.array_equal(reg.transform, cand.frame)
    with pytest.raises(ValueError, match="refine: 'magic'"):
        scene_path.refine_frame(art, 0, cand, points, "magic")
