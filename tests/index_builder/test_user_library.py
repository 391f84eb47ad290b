"""Artifacts from a user library: built with an existing model (no training), extended into a new version that
keeps the base's entries and records its lineage; mismatched checkpoints and duplicate ids are refused.

    pytest tests/index_builder/test_user_library.py
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from dme.dtw_mt import dtw_mt_matrix
from index_builder.artifact import ArtifactError, load_artifact, verify_artifact
from index_builder.cli import build_index_main
from index_builder.inputs import part_inputs
from index_builder.testing import LinearModel, build_tiny_artifact, load_linear_model
from index_builder.user_library import build_from_library, extend_artifact, resolve_checkpoint

LIB = Path(__file__).resolve().parents[1] / "fixtures" / "user_library"
DEMO_IDS = ["drawer-pull-1", "drawer-pull-2", "knob-turn-1", "pantry-open-1"]


@pytest.fixture()
def ckpt(tmp_path: Path) -> Path:
    return LinearModel(3).save(tmp_path / "ckpt")


def test_build_from_the_fixture(tmp_path: Path, ckpt: Path) -> None:
    m = build_from_library(LIB, ckpt, tmp_path / "art", model_loader=load_linear_model)
    assert m["counts"]["trajectories"] == 4 and m["library_version"] == 1
    assert m["config"]["dataset"] == "user-library" and m["dataset"]["name"] == "user-library:test-kitchen"
    assert m["lineage"][0]["demo_ids"] == DEMO_IDS and m["lineage"][0]["source"] == str(LIB)
    art = load_artifact(tmp_path / "art", load_linear_model)
    assert [e.demo_id for e in art.library.entries] == DEMO_IDS
    assert art.library.entries[0].instruction == "pull the drawer open"
    assert art.segments is not None and art.segments.segment_names == (
        "kitchen_drawer/handle",
        "stove/knob",
        "pantry/door_handle",
    )
    assert art.dtw is not None and art.dtw.shape == (4, 4)
    # a query embedded by the same model searches the four trajectories
    model = load_linear_model(ckpt)
    knob = np.load(LIB / "parts/knob.npy")
    pc, bow = part_inputs(model, knob, ["turn", "the", "knob"])
    _, ids = art.search(model.embed_pairs(pc[None], bow[None]), 4)
    assert sorted(ids[0].tolist()) == [0, 1, 2, 3]
    # an artifact as --checkpoint: its model directory
    assert resolve_checkpoint(tmp_path / "art") == tmp_path / "art" / "model"
    m2 = build_from_library(LIB, tmp_path / "art", tmp_path / "art2", model_loader=load_linear_model)
    assert m2["files"]["model/linear_model.json"] == m["files"]["model/linear_model.json"]


def test_not_a_checkpoint_is_refused_before_any_work(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(ArtifactError, match="not a loadable model checkpoint"):
        build_from_library(LIB, tmp_path / "empty", tmp_path / "art", model_loader=load_linear_model)
    with pytest.raises(ArtifactError, match="does not exist"):
        build_from_library(LIB, tmp_path / "nowhere", tmp_path / "art", model_loader=load_linear_model)
    assert not (tmp_path / "art").exists()


def test_extend_keeps_the_base_and_records_lineage(tmp_path: Path) -> None:
    base = tmp_path / "base"
    build_tiny_artifact(base)
    before = load_artifact(base, load_linear_model)
    m = extend_artifact(base, LIB, tmp_path / "v2", model_loader=load_linear_model)
    after = load_artifact(tmp_path / "v2", load_linear_model)
    n = len(before.library)
    assert len(after.library) == n + 4 and m["library_version"] == 2
    assert m["artifact_version"] != before.version
    assert [r["library_version"] for r in m["lineage"]] == [1, 2]
    assert m["lineage"][0]["artifact_version"] == before.version
    assert m["lineage"][1]["base_artifact_version"] == before.version and m["lineage"][1]["demo_ids"] == DEMO_IDS
    # the base's rows are untouched, the new ones follow with fresh ids
    assert np.array_equal(after.library.embeddings[:n], before.library.embeddings)
    assert np.array_equal(after.library.ids[:n], before.library.ids)
    assert after.library.ids[n:].tolist() == list(
        range(int(before.library.ids.max()) + 1, int(before.library.ids.max()) + 5)
    )
    assert [e.demo_id for e in after.library.entries[n:]] == DEMO_IDS
    for r in (0, n - 1):
        assert np.array_equal(after.library.raw_trajectory(r).positions, before.library.raw_trajectory(r).positions)
    # the new embeddings are the base model's
    fresh = build_from_library(LIB, base, tmp_path / "fresh", model_loader=load_linear_model)
    assert fresh["counts"]["trajectories"] == 4
    alone = load_artifact(tmp_path / "fresh", load_linear_model)
    assert np.array_equal(after.library.embeddings[n:], alone.library.embeddings)
    # DTW-MT: exactly the matrix a full build of all trajectories computes
    trajs = [after.library.raw_trajectory(r) for r in range(len(after.library))]
    assert np.array_equal(after.dtw, dtw_mt_matrix(trajs, use_cache=False, progress=False).astype(np.float32))
    # segments: the base's kept in front, the three new parts appended
    assert before.segments is not None and after.segments is not None
    k = len(before.segments)
    assert len(after.segments) == k + 3
    assert (after.segments.grids[:k] != before.segments.grids).nnz == 0
    assert after.segments.segment_names[k:] == ("kitchen_drawer/handle", "stove/knob", "pantry/door_handle")
    # a third version on top: lineage grows, in place over --base by default
    shutil.copytree(LIB, tmp_path / "more")
    lines = (tmp_path / "more/demos.jsonl").read_text().replace('"id": "', '"id": "v3-')
    (tmp_path / "more/demos.jsonl").write_text(lines)
    m3 = extend_artifact(tmp_path / "v2", tmp_path / "more", model_loader=load_linear_model)
    assert m3["library_version"] == 3 and len(m3["lineage"]) == 3
    assert verify_artifact(tmp_path / "v2")["artifact_version"] == m3["artifact_version"]


def test_extend_refuses_duplicate_ids_and_another_model(tmp_path: Path) -> None:
    base = tmp_path / "base"
    build_from_library(LIB, LinearModel(3).save(tmp_path / "ckpt"), base, model_loader=load_linear_model)
    version = verify_artifact(base)["artifact_version"]
    with pytest.raises(ArtifactError, match=r"demo ids 'drawer-pull-1', 'drawer-pull-2', .* already in the base"):
        extend_artifact(base, LIB, model_loader=load_linear_model)
    other = LinearModel(4).save(tmp_path / "other")
    with pytest.raises(ArtifactError, match=r"not the model of the base artifact .*linear_model.json differ"):
        extend_artifact(base, LIB, tmp_path / "v2", checkpoint=other, model_loader=load_linear_model)
    assert verify_artifact(base)["artifact_version"] == version and not (tmp_path / "v2").exists()


def test_cli_argument_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert build_index_main(["--base", str(tmp_path)]) == 2
    assert "--base and --add go together" in capsys.readouterr().err
    assert build_index_main(["--library", str(LIB)]) == 2
    assert "--checkpoint and --out are required" in capsys.readouterr().err
    broken = LIB.parent / "user_library_broken" / "bad_gripper"
    (tmp_path / "ckpt").mkdir()
    assert (
        build_index_main(
            ["--library", str(broken), "--checkpoint", str(tmp_path / "ckpt"), "--out", str(tmp_path / "a")]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "not a loadable model checkpoint" in err
