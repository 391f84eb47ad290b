"""dme build-index --segments-dataset: the segment database (part ranking) comes from another dataset than the
library, and the manifest records which; an unknown dataset is refused before anything is published. Also the
CLI's --dtw-matrix-max, and --scene-segmentation (settings for the service's scenes only).

pytest tests/index_builder/test_build_segments_dataset.py
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import pytest

import index_builder.builder as builder
from dme.data.dataset import Dataset
from index_builder.artifact import ArtifactError, load_artifact
from index_builder.builder import BuildConfig, build_artifact
from index_builder.cli import configure
from index_builder.testing import LinearModel, load_linear_model, tiny_dataset


def _names(art: Path) -> set[str]:
    db = load_artifact(art, load_linear_model).segments
    assert db is not None
    return {n.split("/", 1)[0] for n in db.segment_names}


def test_segments_come_from_the_named_dataset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    library = tiny_dataset(seed=0)
    small = tiny_dataset(n_pairs=4, seed=1)  # renamed: other object ids than the library's
    pairs = [replace(p, object_id="seg-" + p.object_id) for p in small.pairs]
    other = Dataset("other", {"seg-" + k: v for k, v in small.folds.items()}, pairs, small.demos)
    loaded: list[str] = []
    monkeypatch.setattr(builder, "load_dataset", lambda name, *a, **k: loaded.append(name) or other)

    own = build_artifact(BuildConfig(str(ckpt)), tmp_path / "own", load_linear_model, dataset=library)
    assert _names(tmp_path / "own") == {p.object_id for p in library.pairs} and not loaded
    m = build_artifact(
        BuildConfig(str(ckpt), segments_dataset="household"), tmp_path / "art", load_linear_model, dataset=library
    )
    assert loaded == ["household"]
    assert _names(tmp_path / "art") == {p.object_id for p in other.pairs}
    assert m["config"]["segments_dataset"] == "household" and own["config"]["segments_dataset"] is None
    assert m["counts"]["trajectories"] == own["counts"]["trajectories"]  # the library is the same


def test_scene_segmentation_reaches_the_served_scenes_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import dme.segmentation.training_segments as training_segments

    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    library = tiny_dataset(seed=0)
    own = build_artifact(BuildConfig(str(ckpt)), tmp_path / "own", load_linear_model, dataset=library)
    seen = []  # the segmentation the training scenes are segmented with

    def fake_database(ds, folds, rank_config, seg_config):
        seen.append(seg_config)
        return load_artifact(tmp_path / "own", load_linear_model).segments

    monkeypatch.setattr(training_segments, "build_segment_database", fake_database)
    with_scenes = replace(library, scenes={"s": object()})  # only its being non-empty matters here
    config = BuildConfig(str(ckpt), segmentation={"voxel_size": 0.005}, scene_segmentation={"panels": True})
    m = build_artifact(config, tmp_path / "art", load_linear_model, dataset=with_scenes)
    assert len(seen) == 1 and not seen[0].panels and seen[0].voxel_size == 0.005
    served = load_artifact(tmp_path / "art", load_linear_model).segments.segmentation
    assert served.panels and served.voxel_size == 0.005
    assert m["config"]["scene_segmentation"] == {"panels": True} and own["config"]["scene_segmentation"] == {}


def test_unknown_segments_dataset_is_refused(tmp_path: Path) -> None:
    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    with pytest.raises(ArtifactError, match="--segments-dataset 'nope'"):
        build_artifact(
            BuildConfig(str(ckpt), segments_dataset="nope"), tmp_path / "art", load_linear_model, dataset=tiny_dataset()
        )
    assert not (tmp_path / "art").exists()


def test_cli_option() -> None:
    parser = configure(argparse.ArgumentParser())
    base = ["--checkpoint", "c", "--out", "o"]
    assert parser.parse_args(base).segments_dataset is None
    assert parser.parse_args([*base, "--segments-dataset", "synthetic"]).segments_dataset == "synthetic"
    assert parser.parse_args(base).dtw_matrix_max == 5000
    assert parser.parse_args([*base, "--dtw-matrix-max", "0"]).dtw_matrix_max == 0
    assert parser.parse_args([*base, "--scene-segmentation", "panels=true"]).scene_segmentation == ["panels=true"]
