"""The Sung et al. (ISRR 2015)-style prior model (docs/method.md §5 "Sung et al."): one network that scores a joint
(point cloud, language, trajectory) input; inference scores every pool trajectory for every query.

    p (D_p) → 250 ┐
    l (|V|) → 150 ├─ concatenated → 125 → 25 → score (1)
    τ (150) → 100 ┘

The first joint layer is linear in the concatenation, so it is computed as W_p·h_p + W_l·h_l + W_τ·h_τ: the
per-query and per-trajectory halves are computed once and broadcast over (query × pool) — the same function, just
without repeating the shared work. Training uses the DME sets (T_S, T_D) with a ranking hinge (margin 1 by
default, ``train.margin``) against the highest-scoring irrelevant trajectory. Timing: :func:`score_all`.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn

from dme.evaluation.protocol import FoldSplit
from dme.model.config import ModelConfig, RunConfig, TrainConfig
from dme.model.data import FoldData
from dme.model.network import make_activation
from dme.model.pretrain import train_autoencoder
from dme.model.train import fit_network, run_fine_tuning
from dme.model.trained import TrainedModel

JOINT_1 = 125
JOINT_2 = 25


class Sung2015Network(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        c = config
        self.config = config
        self.pc1 = nn.Linear(c.pc_dim, c.h1_pc)
        self.lang1 = nn.Linear(c.lang_dim, c.h1_lang)
        self.traj1 = nn.Linear(c.traj_dim, c.h1_traj)
        self.joint_p = nn.Linear(c.h1_pc, JOINT_1)  # the three blocks of one joint layer over the concatenation
        self.joint_l = nn.Linear(c.h1_lang, JOINT_1, bias=False)
        self.joint_t = nn.Linear(c.h1_traj, JOINT_1, bias=False)
        self.joint2 = nn.Linear(JOINT_1, JOINT_2)
        self.out = nn.Linear(JOINT_2, 1)
        self.act = make_activation(c)
        self.drop = nn.Dropout(c.dropout)

    def query_part(self, pc: torch.Tensor, bow: torch.Tensor) -> torch.Tensor:
        hp = self.drop(self.act(self.pc1(pc)))
        hl = self.drop(self.act(self.lang1(bow)))
        return self.joint_p(hp) + self.joint_l(hl)

    def traj_part(self, traj: torch.Tensor) -> torch.Tensor:
        return self.joint_t(self.drop(self.act(self.traj1(traj))))

    def forward(self, pc: torch.Tensor, bow: torch.Tensor, traj: torch.Tensor) -> torch.Tensor:
        """(B, P) scores of every (query, trajectory) combination."""
        h = self.drop(self.act(self.query_part(pc, bow)[:, None, :] + self.traj_part(traj)[None, :, :]))
        h = self.drop(self.act(self.joint2(h)))
        return self.out(h).squeeze(-1)

    def score_joint(self, pc: torch.Tensor, bow: torch.Tensor, traj: torch.Tensor) -> torch.Tensor:
        """(B,) scores of B aligned (p, l, τ) triples."""
        h = self.drop(self.act(self.query_part(pc, bow) + self.traj_part(traj)))
        return self.out(self.drop(self.act(self.joint2(h)))).squeeze(-1)


def score_all(net: Sung2015Network, pc: np.ndarray, bow: np.ndarray, traj: np.ndarray) -> np.ndarray:
    """(B, P) float32 scores of B queries against P (normalised) pool trajectories; every (query, τ) is scored."""
    net.eval()
    with torch.no_grad():
        return net(torch.as_tensor(pc), torch.as_tensor(bow), torch.as_tensor(traj)).numpy()


def time_score_all(net: Sung2015Network, pool_size: int = 962, repeats: int = 100, seed: int = 0) -> float:
    """Mean seconds per query to score a pool of ``pool_size`` trajectories (inputs prepared beforehand)."""
    rng = np.random.default_rng(seed)
    c = net.config
    pc = rng.random((1, c.pc_dim), dtype=np.float32)
    bow = rng.random((1, c.lang_dim), dtype=np.float32)
    traj = rng.standard_normal((pool_size, c.traj_dim), dtype=np.float32)
    score_all(net, pc, bow, traj)
    t0 = time.perf_counter()
    for _ in range(repeats):
        score_all(net, pc, bow, traj)
    return (time.perf_counter() - t0) / repeats


def _train_sung2015(
    net: Sung2015Network, data: FoldData, cfg: TrainConfig, gen: torch.Generator
) -> tuple[list[dict[str, float]], dict[str, float]]:
    if cfg.pretrain != "none":  # SDA of the three first layers, as the DME branches
        act = net.act
        stages = ((net.pc1, data.pc, "SDA pc"), (net.lang1, data.bow, "SDA lang"), (net.traj1, data.traj, "SDA traj"))
        for layer, x, desc in stages:
            params = list(layer.parameters())
            train_autoencoder(lambda v, layer=layer: act(layer(v)), params, x, layer.out_features, cfg, gen, desc)
    return run_fine_tuning(net, data, cfg, gen, "sung2015")


def fit_sung2015(split: FoldSplit, config: RunConfig) -> TrainedModel:
    return fit_network(split, config, Sung2015Network, _train_sung2015)
