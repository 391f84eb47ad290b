"""``dme train``: writes a checkpoint; ``--config`` of that checkpoint reproduces it bit for bit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from safetensors.numpy import load_file

import dme.data
import dme.model.method
from dme.cli import main as dme_main
from dme.evaluation.protocol import FoldSplit


def test_train_writes_a_reproducible_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, tiny_split: FoldSplit
) -> None:
    ds, dtw = tiny_split.dataset, tiny_split.dtw
    monkeypatch.setattr(dme.data, "load_dataset", lambda name, path=None, **kw: ds)
    monkeypatch.setattr(dme.model.method, "dataset_dtw_matrix", lambda d: dtw)
    args = ["--dataset", "synthetic", "--fold", "2", "--method", "dme-lmnn", "--no-progress"]
    args += ["--set", "train.max_epochs=2", "--set", "train.sda_epochs=1", "--set", "train.embed_pretrain_epochs=1"]
    assert dme_main(["train", *args, "--out", str(tmp_path / "a")]) == 0
    cfg = json.loads((tmp_path / "a" / "config.json").read_text())
    assert cfg["fold"] == 2 and cfg["method"] == "dme-lmnn" and cfg["train"]["margin"] == "constant"
    assert cfg["train"]["max_epochs"] == 2 and cfg["model"]["lang_dim"] > 1
    assert dme_main(["train", "--config", str(tmp_path / "a" / "config.json"), "--out", str(tmp_path / "b")]) == 0
    wa, wb = load_file(str(tmp_path / "a" / "model.safetensors")), load_file(str(tmp_path / "b" / "model.safetensors"))
    assert wa.keys() == wb.keys() and all((wa[k] == wb[k]).all() for k in wa)
    assert dme_main(["train", *args, "--fold", "all", "--out", str(tmp_path / "c")]) == 0
    assert json.loads((tmp_path / "c" / "meta.json").read_text())["fold"] == "all"
