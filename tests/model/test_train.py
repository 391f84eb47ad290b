"""Training on the tiny dataset: it overfits, it is deterministic, every variant and sung2015 run."""

from __future__ import annotations

import numpy as np
import pytest

from dme.evaluation.protocol import FoldSplit
from dme.model.method import make_method
from dme.model.sung2015 import Sung2015Network, score_all, time_score_all

FAST = {
    "eval_every": 0,
    "max_epochs": 25,
    "sda_epochs": 3,
    "embed_pretrain_epochs": 3,
    "batch_size": 16,
    "progress": False,
}


def _motion_accuracy(split: FoldSplit, method, pair_ids) -> float:  # type: ignore[no-untyped-def]
    ds = split.dataset
    picks = method.predict(split, pair_ids)
    got = [ds.pair_by_id[ds.demos[r].pair_id].motion for r in picks]
    want = [ds.pair_by_id[p].motion for p in pair_ids]
    return float(np.mean([g == w for g, w in zip(got, want, strict=True)]))


def test_dme_overfits_a_small_training_set(tiny_split: FoldSplit) -> None:
    m = make_method("dme", **FAST)
    m.fit(tiny_split)
    assert _motion_accuracy(tiny_split, m, tiny_split.train_pairs) >= 0.9
    assert _motion_accuracy(tiny_split, m, tiny_split.test_pairs) >= 0.8  # the word decides the motion
    assert all(r in set(tiny_split.pool.tolist()) for r in m.predict(tiny_split, tiny_split.test_pairs))


def test_training_is_deterministic(tiny_split: FoldSplit) -> None:
    kw = {**FAST, "max_epochs": 3}
    a, b = make_method("dme", **kw), make_method("dme", **kw)
    a.fit(tiny_split)
    b.fit(tiny_split)
    pairs = tiny_split.test_pairs
    np.testing.assert_array_equal(a.scores(tiny_split, pairs), b.scores(tiny_split, pairs))


@pytest.mark.parametrize("name", ["dme-no-pretrain", "dme-sda", "dme-lmnn", "sung2015"])
def test_variants_train_and_predict(tiny_split: FoldSplit, name: str) -> None:
    m = make_method(name, **{**FAST, "max_epochs": 15})
    m.fit(tiny_split)
    assert m.trained is not None and m.trained.history
    assert _motion_accuracy(tiny_split, m, tiny_split.train_pairs) >= 0.6


def test_sung2015_scores_every_pool_trajectory(tiny_split: FoldSplit) -> None:
    m = make_method("sung2015", **{**FAST, "max_epochs": 2})
    m.fit(tiny_split)
    net = m.trained.network  # type: ignore[union-attr]
    assert isinstance(net, Sung2015Network)
    rng = np.random.default_rng(0)
    pc = rng.random((2, net.config.pc_dim), dtype=np.float32)
    bow = rng.random((2, net.config.lang_dim), dtype=np.float32)
    traj = rng.random((9, 150), dtype=np.float32)
    s = score_all(net, pc, bow, traj)
    assert s.shape == (2, 9)
    import torch

    with torch.no_grad():
        joint = net.score_joint(torch.from_numpy(pc[[1]]), torch.from_numpy(bow[[1]]), torch.from_numpy(traj[[4]]))
    np.testing.assert_allclose(s[1, 4], float(joint[0]), rtol=1e-5, atol=1e-6)
    assert time_score_all(net, pool_size=50, repeats=2) > 0


def test_pair_balanced_weights_give_every_pair_the_same_total(tiny_split: FoldSplit) -> None:
    from dme.model.config import TrainConfig
    from dme.model.data import build_fold_data
    from dme.model.train import example_weights

    data = build_fold_data(tiny_split, TrainConfig(progress=False))
    w = example_weights(data)
    assert w.shape == (len(data.examples),)
    assert float(w.mean()) == pytest.approx(1.0)
    pairs = data.examples[:, 0]
    totals = [float(w[pairs == p].sum()) for p in pairs.unique()]
    np.testing.assert_allclose(totals, totals[0], rtol=1e-5)


@pytest.mark.parametrize("over", [{"delta_scale": 0.05}, {"pair_balanced": True}])
def test_dme_with_scaled_or_balanced_margins_still_learns(tiny_split: FoldSplit, over: dict) -> None:  # type: ignore[type-arg]
    m = make_method("dme", **{**FAST, **over})
    m.fit(tiny_split)
    assert _motion_accuracy(tiny_split, m, tiny_split.test_pairs) >= 0.8


def test_mbr_decoding_is_the_consensus_of_the_same_scores(tiny_split: FoldSplit) -> None:
    from dme.evaluation.decoding import mbr_pick

    m = make_method("dme+mbr", **{**FAST, "max_epochs": 15})
    m.fit(tiny_split)
    assert m.name == "dme+mbr" and m.trained is not None and m.trained.config.train.decode == "mbr"
    pairs = tiny_split.test_pairs
    pool = np.asarray(tiny_split.pool, np.int64)
    expected = pool[mbr_pick(m.scores(tiny_split, pairs), tiny_split.dtw[np.ix_(pool, pool)], 0.25)]
    np.testing.assert_array_equal(m.predict(tiny_split, pairs), expected)
    assert _motion_accuracy(tiny_split, m, pairs) >= 0.8
