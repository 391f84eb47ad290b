"""dme build-index --segmentation / --ranking: the settings reach the artifact's segment database, which records
the segmentation (so the scene path segments with it); bad settings are refused with a message.

pytest tests/index_builder/test_build_scene_settings.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from index_builder.artifact import ArtifactError, load_artifact
from index_builder.builder import BuildConfig, build_artifact
from index_builder.cli import configure, run
from index_builder.testing import LinearModel, load_linear_model, tiny_dataset


def test_settings_reach_the_database(tmp_path: Path) -> None:
    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    cfg = BuildConfig(str(ckpt), segmentation={"panels": True, "panel": {"max_panels": 5}}, ranking={"size_sigma": 0.7})
    build_artifact(cfg, tmp_path / "art", load_linear_model, dataset=tiny_dataset())
    db = load_artifact(tmp_path / "art", load_linear_model).segments
    assert db is not None
    assert db.config.size_sigma == 0.7 and db.config.language == "bow"
    assert db.segmentation is not None
    assert db.segmentation.panels and db.segmentation.panel.max_panels == 5


@pytest.mark.parametrize(("flag", "value"), [("segmentation", {"no_such_key": 1}), ("ranking", {"k_q": 3})])
def test_unknown_settings_are_refused(tmp_path: Path, flag: str, value: dict) -> None:
    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    with pytest.raises(ArtifactError, match="settings"):
        build_artifact(BuildConfig(str(ckpt), **{flag: value}), tmp_path / "art", load_linear_model, tiny_dataset())
    assert not (tmp_path / "art").exists()


def test_cli_parses_settings() -> None:
    args = configure(argparse.ArgumentParser()).parse_args(
        ["--checkpoint", "c", "--out", "o", "--segmentation", "panels=true", "--ranking", "size_sigma=0.5"]
    )
    assert args.segmentation == ["panels=true"] and args.ranking == ["size_sigma=0.5"]
    assert callable(run)
