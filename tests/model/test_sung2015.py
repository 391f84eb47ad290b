"""sung2015 must not collapse to one score for every trajectory (dead ReLUs at the joint layers, synthetic data).

The collapse: the hinge against the highest-scoring irrelevant τ pushes down whichever joint units fire for it;
once every unit of a ReLU joint layer is off, every (p, l, τ) gets the output bias, the loss is exactly the margin
(1.000) and no gradient flows again. The leaky joint layers (the sung2015 default) keep a gradient.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from dme.evaluation.protocol import FoldSplit
from dme.model.config import config_for_method
from dme.model.data import build_fold_data
from dme.model.losses import margin_hinge
from dme.model.method import make_method
from dme.model.pretrain import _adadelta
from dme.model.sung2015 import Sung2015Network


def test_sung2015_default_is_leaky() -> None:
    assert config_for_method("sung2015").model.activation == "leaky_relu"
    assert config_for_method("sung2015").model.leaky_slope == 0.2
    assert config_for_method("dme").model.activation == "relu"


def test_leaky_slope_reaches_the_layers() -> None:
    from dme.model.config import ModelConfig
    from dme.model.network import make_activation

    x = torch.tensor([-1.0, 2.0])
    for slope in (0.01, 0.2):
        act = make_activation(ModelConfig(activation="leaky_relu", leaky_slope=slope))
        assert torch.allclose(act(x), torch.tensor([-slope, 2.0]))
    net = Sung2015Network(ModelConfig(pc_dim=8, lang_dim=5, activation="leaky_relu", leaky_slope=0.2))
    assert isinstance(net.act, torch.nn.LeakyReLU) and net.act.negative_slope == 0.2
    with pytest.raises(ValueError, match="leaky_slope"):
        ModelConfig(leaky_slope=0.0)


def _train_from_dead_joint_layer(split: FoldSplit, activation: str, steps: int = 150) -> tuple[float, float]:
    cfg = config_for_method("sung2015", **{"train.progress": False})
    data = build_fold_data(split, cfg.train)
    torch.manual_seed(0)
    torch.set_num_threads(1)
    mcfg = replace(cfg.model, pc_dim=int(data.pc.shape[1]), lang_dim=len(data.vocab), activation=activation)
    net = Sung2015Network(mcfg)
    with torch.no_grad():
        net.joint2.bias.fill_(-2.0)  # every unit of the second joint layer off for every input
    opt = _adadelta(list(net.parameters()), cfg.train)
    ex = data.examples[torch.randperm(len(data.examples), generator=torch.Generator().manual_seed(0))[:32]]
    pi, tj = ex[:, 0], ex[:, 1]
    for _ in range(steps):
        s = net(data.pc[pi], data.bow[pi], data.traj)
        loss, _ = margin_hinge(s, tj, data.delta[tj], data.irrelevant[pi], 0.0, "constant")
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        s = net(data.pc, data.bow, data.traj)
        loss, _ = margin_hinge(s[pi], tj, data.delta[tj], data.irrelevant[pi], 0.0, "constant")
    return float(loss), float(s.std(dim=1).mean())


def test_relu_joint_layer_stays_dead(tiny_split: FoldSplit) -> None:
    loss, spread = _train_from_dead_joint_layer(tiny_split, "relu")
    assert loss == pytest.approx(1.0, abs=1e-6)  # exactly the margin: constant scores
    assert spread == 0.0


def test_leaky_joint_layer_recovers(tiny_split: FoldSplit) -> None:
    loss, spread = _train_from_dead_joint_layer(tiny_split, "leaky_relu")
    assert loss < 0.9
    assert spread > 1e-3


def test_sung2015_fit_moves_below_the_margin(tiny_split: FoldSplit) -> None:
    fast = {"eval_every": 0, "max_epochs": 15, "sda_epochs": 3, "batch_size": 16, "progress": False}
    m = make_method("sung2015", **fast)
    m.fit(tiny_split)
    assert m.trained is not None
    assert min(h["loss"] for h in m.trained.history) < 0.5
    s = m.scores(tiny_split, tiny_split.test_pairs)
    assert np.all(s.std(axis=1) > 1e-3)  # scores differ across the pool's trajectories
