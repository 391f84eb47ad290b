"""Checkpoints: files present, no pickle, bit-identical embeddings after a round trip, inputs as in training."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dme.data.types import Instruction, Pair
from dme.evaluation.protocol import FoldSplit
from dme.model.checkpoint import FILES, load_checkpoint, save_checkpoint
from dme.model.config import RunConfig
from dme.model.data import pair_inputs_for
from dme.model.inputs import demo_encodings
from dme.model.method import make_method


@pytest.fixture(scope="module")
def trained(tiny_split: FoldSplit):  # type: ignore[no-untyped-def]
    m = make_method("dme", eval_every=0, max_epochs=2, sda_epochs=1, embed_pretrain_epochs=1, progress=False)
    m.fit(tiny_split)
    return m


def test_round_trip_gives_identical_embeddings(tmp_path: Path, tiny_split: FoldSplit, trained) -> None:  # type: ignore[no-untyped-def]
    t = trained.trained
    save_checkpoint(tmp_path / "ckpt", t, dataset=tiny_split.dataset, fold=1)
    assert all((tmp_path / "ckpt" / f).is_file() for f in FILES)
    meta = json.loads((tmp_path / "ckpt" / "meta.json").read_text())
    assert meta["data_content_hash"] == tiny_split.dataset.content_hash and meta["fold"] == 1
    assert RunConfig.from_json((tmp_path / "ckpt" / "config.json").read_text()) == t.config
    loaded = load_checkpoint(tmp_path / "ckpt")
    pairs = tiny_split.test_pairs
    pc, bow = pair_inputs_for(tiny_split, pairs, t.vocab, t.norm, True)
    traj = t.norm.traj(demo_encodings(tiny_split.dataset)[tiny_split.pool])
    z_pl = loaded.embed_pairs(pc.numpy(), bow.numpy())
    z_t = loaded.embed_trajectories(traj)
    assert z_pl.dtype == np.float32 and z_pl.shape == (len(pairs), 25)
    net = t.network.eval()
    import torch

    with torch.no_grad():
        np.testing.assert_array_equal(z_pl, net.embed_pl(pc, bow).numpy())
        np.testing.assert_array_equal(z_t, net.embed_traj(torch.from_numpy(traj)).numpy())
    raw = demo_encodings(tiny_split.dataset)[tiny_split.pool]
    np.testing.assert_array_equal(loaded.trajectory_inputs(raw), traj)
    # the service path: inputs rebuilt from a Pair equal the training inputs
    for i, p in enumerate(pairs):
        pc1, bow1 = loaded.pair_inputs(tiny_split.dataset.pair_by_id[p])
        np.testing.assert_array_equal(pc1[0], pc.numpy()[i])
        np.testing.assert_array_equal(bow1[0], bow.numpy()[i])


def test_unknown_words_are_counted(tmp_path: Path, trained) -> None:  # type: ignore[no-untyped-def]
    save_checkpoint(tmp_path / "c", trained.trained)
    loaded = load_checkpoint(tmp_path / "c")
    grid = np.zeros((10, 10, 10), np.float32)
    pair = Pair(0, "x", Instruction("push the zorblax zorblax"), grid=grid)
    _, bow = loaded.pair_inputs(pair)
    assert bow[0, 0] == 2.0  # <unk>
    assert bow[0, loaded.vocab.index["push"]] == 1.0 and bow.sum() == 4.0
    _, bow2 = loaded.pair_inputs(grid=grid, text="Push the zorblax, zorblax!")
    np.testing.assert_array_equal(bow, bow2)


def test_load_refuses_incomplete_directories(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"model\.safetensors"):
        load_checkpoint(tmp_path)


def test_pair_inputs_rebuild_training_inputs_from_points_and_scene(tmp_path: Path, tiny_part_split: FoldSplit) -> None:
    split = tiny_part_split
    m = make_method("dme-no-pretrain", eval_every=0, max_epochs=1, progress=False)
    m.fit(split)
    t = m.trained
    assert t is not None and t.norm.pc_features == "compact" and t.config.model.pc_dim == 2000
    save_checkpoint(tmp_path / "p", t, dataset=split.dataset)
    loaded = load_checkpoint(tmp_path / "p")
    ds = split.dataset
    pairs = split.test_pairs[:3]
    pc, bow = pair_inputs_for(split, pairs, t.vocab, t.norm, True)
    for i, p in enumerate(pairs):
        pair = ds.pair_by_id[p]
        pc1, bow1 = loaded.pair_inputs(pair, scene=ds.scenes[pair.object_id])
        np.testing.assert_array_equal(pc1[0], pc.numpy()[i])
        np.testing.assert_array_equal(bow1[0], bow.numpy()[i])
        pc_plain, _ = loaded.pair_inputs((pair.part.points, pair.instruction.tokens))  # type: ignore[union-attr]
        assert not np.array_equal(pc_plain[0], pc.numpy()[i])  # the scene context is part of the input
