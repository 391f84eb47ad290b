"""Input scaling (``train.pc_norm``): each mode against a hand computation, the JSON round trip, old files, and a
checkpoint whose service path rebuilds the scaled training inputs.

pytest tests/model/test_inputs.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dme.evaluation.protocol import FoldSplit
from dme.model.checkpoint import load_checkpoint, save_checkpoint
from dme.model.config import TrainConfig
from dme.model.data import pair_inputs_for
from dme.model.inputs import Normalization
from dme.model.method import make_method

RNG = np.random.default_rng(0)
PC = np.abs(RNG.normal(size=(20, 30))).astype(np.float32) * RNG.uniform(0.1, 3.0, (20, 1)).astype(np.float32)
PC[3] = 0.0  # an empty grid stays zero (no division by zero)
TRAJ = RNG.normal(size=(40, 150)).astype(np.float32)


def test_max_scales_by_the_largest_training_value() -> None:
    n = Normalization.fit("coarse", PC, TRAJ, True)
    assert n.pc_norm == "max" and n.pc_mean is None
    np.testing.assert_allclose(n.pc(PC), PC / PC.max(), rtol=1e-6)


def test_l2_rows_are_unit_directions_scaled_to_a_largest_value_of_one() -> None:
    n = Normalization.fit("coarse", PC, TRAJ, True, "l2")
    out = n.pc(PC)
    norms = np.linalg.norm(PC, axis=1, keepdims=True)
    unit = np.where(norms > 0, PC / np.where(norms > 0, norms, 1), 0)
    np.testing.assert_allclose(out, unit / unit.max(), rtol=1e-5, atol=1e-7)
    assert np.abs(out).max() == pytest.approx(1.0) and not out[3].any()
    np.testing.assert_allclose(n.pc(PC * 7.0), out, rtol=1e-5, atol=1e-7)  # a grid's mass no longer matters


def test_l2_center_subtracts_the_training_mean_direction() -> None:
    n = Normalization.fit("coarse", PC, TRAJ, True, "l2-center")
    out = n.pc(PC)
    norms = np.linalg.norm(PC, axis=1, keepdims=True)
    unit = np.where(norms > 0, PC / np.where(norms > 0, norms, 1), 0)
    centred = unit - unit.mean(0)
    np.testing.assert_allclose(out, centred / np.abs(centred).max(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out.mean(0), 0.0, atol=1e-6)


@pytest.mark.parametrize("mode", ["max", "l2", "l2-center"])
def test_json_round_trip(mode: str) -> None:
    n = Normalization.fit("coarse", PC, TRAJ, True, mode)
    back = Normalization.from_json(n.to_json())
    np.testing.assert_array_equal(back.pc(PC), n.pc(PC))
    assert back.pc_norm == mode


def test_files_from_before_pc_norm_load_as_max_and_bad_values_fail() -> None:
    n = Normalization.fit("coarse", PC, TRAJ, True)
    d = json.loads(n.to_json())
    del d["pc_norm"]
    old = Normalization.from_json(json.dumps(d))
    np.testing.assert_array_equal(old.pc(PC), n.pc(PC))
    with pytest.raises(ValueError, match="pc_norm"):
        Normalization("coarse", 1.0, TRAJ[0], TRAJ[0], "zscore")
    with pytest.raises(ValueError, match="pc_mean"):
        Normalization("coarse", 1.0, TRAJ[0], TRAJ[0], "l2-center")
    with pytest.raises(ValueError, match=r"train\.pc_norm"):
        TrainConfig(pc_norm="l1")


def test_a_checkpoint_rebuilds_the_scaled_inputs(tmp_path: Path, tiny_split: FoldSplit) -> None:
    m = make_method("dme", pc_norm="l2-center", eval_every=0, max_epochs=1, pretrain="none", progress=False)
    m.fit(tiny_split)
    t = m.trained
    assert t is not None and t.norm.pc_norm == "l2-center" and t.norm.pc_mean is not None
    save_checkpoint(tmp_path / "c", t, dataset=tiny_split.dataset)
    loaded = load_checkpoint(tmp_path / "c")
    pc, _ = pair_inputs_for(tiny_split, tiny_split.test_pairs, t.vocab, t.norm, True)
    for i, p in enumerate(tiny_split.test_pairs):
        pc1, _ = loaded.pair_inputs(tiny_split.dataset.pair_by_id[p])
        np.testing.assert_array_equal(pc1[0], pc.numpy()[i])
