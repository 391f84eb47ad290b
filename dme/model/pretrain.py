"""Pre-training of the layers below h3 (docs/method.md §3).

1. :func:`pretrain_sda_first_layers` — the first layer of each branch (point cloud, language, trajectory) as a
   sparse denoising auto-encoder: masking noise, an L1 penalty on the hidden code, a linear decoder, MSE.
2. :func:`pretrain_h2_pl` — h2,pl: Φ_P(p) = pc2(h1(p)) and Φ_L(l) = lang2(h1(l)) are embedded against each other:
   l' = argmax_{l ∈ L_D} [Φ_P(p_i)·Φ_L(l) + α·Δ(τ_i, τ_l)], τ_l the medoid of l's pair, L_D the languages whose
   medoid is farther than t_D from τ*_i; hinge |Δ(τ_i, τ_l') + Φ_P·Φ_L(l') − Φ_P·Φ_L(l_i)|_+.
3. :func:`pretrain_h2_traj` — h2,τ: the trajectory branch duplicated with shared weights; the anchor is τ*_i,
   the positive τ_i ∈ T_{i,S}, the violator τ' ∈ T_{i,D} (the same loss-augmented hinge).
The ``sda`` variant replaces 2 and 3 by denoising auto-encoders of h2,pl (input [h1_p, h1_l]) and h2,τ.

With multiple segmentations (``dme.model.data``) every stage sees the extra pairs and their re-expressed demos, and
stage 1's point-cloud auto-encoder also every candidate segment of the training scenes (``FoldData.pc_pretrain``);
the h2,pl stages need an instruction per point cloud, so candidates without one are not in them.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn
from tqdm import tqdm

from dme.model.config import TrainConfig
from dme.model.data import FoldData
from dme.model.losses import margin_hinge
from dme.model.network import DMENetwork


def _batches(n: int, size: int, gen: torch.Generator) -> list[torch.Tensor]:
    perm = torch.randperm(n, generator=gen)
    return [perm[i : i + size] for i in range(0, n, size)]


def _fit_epochs(
    opt: torch.optim.Optimizer,
    loss_of: Callable[[torch.Tensor], torch.Tensor],
    n: int,
    batch_size: int,
    epochs: int,
    gen: torch.Generator,
    desc: str,
    progress: bool,
    digits: int = 3,
) -> float:
    """Minibatch epochs over ``n`` examples (shuffled by ``gen``); returns the last epoch's mean loss."""
    last = float("nan")
    bar = tqdm(range(epochs), desc=desc, disable=not progress, leave=False)
    for _ in bar:
        total, count = 0.0, 0
        for idx in _batches(n, batch_size, gen):
            loss = loss_of(idx)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            count += len(idx)
        last = total / max(count, 1)
        bar.set_postfix(loss=f"{last:.{digits}f}")
    return last


def train_autoencoder(
    encoder: Callable[[torch.Tensor], torch.Tensor],
    params: list[nn.Parameter],
    inputs: torch.Tensor,
    hidden_dim: int,
    cfg: TrainConfig,
    gen: torch.Generator,
    desc: str,
) -> float:
    """Sparse denoising auto-encoder training of ``encoder`` on ``inputs``; returns the last epoch's loss."""
    decoder = nn.Linear(hidden_dim, inputs.shape[1])
    opt = torch.optim.Adam([*params, *decoder.parameters()], lr=cfg.sda_lr)

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        x = inputs[idx]
        keep = (torch.rand(x.shape, generator=gen) >= cfg.sda_noise).to(x.dtype)
        h = encoder(x * keep)
        return nn.functional.mse_loss(decoder(h), x) + cfg.sda_sparsity * h.abs().mean()

    return _fit_epochs(opt, loss_of, len(inputs), cfg.sda_batch_size, cfg.sda_epochs, gen, desc, cfg.progress, 4)


def pretrain_sda_first_layers(net: DMENetwork, data: FoldData, cfg: TrainConfig, gen: torch.Generator) -> None:
    """pc1 on ``data.pc_pretrain`` (the training pairs' inputs, plus every candidate segment of the training scenes
    with multiple segmentations), lang1 on the bags of words, traj1 on the training pool."""
    act = net.act
    train_autoencoder(
        lambda x: act(net.pc1(x)), list(net.pc1.parameters()), data.pc_pretrain, net.config.h1_pc, cfg, gen, "SDA pc"
    )
    train_autoencoder(
        lambda x: act(net.lang1(x)), list(net.lang1.parameters()), data.bow, net.config.h1_lang, cfg, gen, "SDA lang"
    )
    train_autoencoder(
        lambda x: act(net.traj1(x)), list(net.traj1.parameters()), data.traj, net.config.h1_traj, cfg, gen, "SDA traj"
    )


def pretrain_sda_second_layers(net: DMENetwork, data: FoldData, cfg: TrainConfig, gen: torch.Generator) -> None:
    act, c = net.act, net.config
    with torch.no_grad():
        h1 = torch.cat([act(net.pc1(data.pc)), act(net.lang1(data.bow))], 1)
        h1t = act(net.traj1(data.traj))
    train_autoencoder(
        lambda x: act(net.pc2(x[:, : c.h1_pc]) + net.lang2(x[:, c.h1_pc :])),
        [*net.pc2.parameters(), *net.lang2.parameters()],
        h1,
        c.h2_pl,
        cfg,
        gen,
        "SDA h2,pl",
    )
    train_autoencoder(lambda x: act(net.traj2(x)), list(net.traj2.parameters()), h1t, c.h2_traj, cfg, gen, "SDA h2,τ")


def _adadelta(params: list[nn.Parameter], cfg: TrainConfig) -> torch.optim.Optimizer:
    return torch.optim.Adadelta(params, lr=cfg.lr, rho=cfg.rho, weight_decay=cfg.weight_decay)


def pretrain_h2_pl(net: DMENetwork, data: FoldData, cfg: TrainConfig, gen: torch.Generator) -> float:
    params = [*net.pc1.parameters(), *net.lang1.parameters(), *net.pc2.parameters(), *net.lang2.parameters()]
    pair_delta = data.pair_delta  # (P, N)
    lang_irrelevant = data.delta[data.medoid][:, data.medoid] > cfg.t_d  # (N, N) between pair medoids

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        pi, tj = data.examples[idx, 0], data.examples[idx, 1]
        s = net.phi_p2(data.pc[pi]) @ net.phi_l2(data.bow).T  # (B, N)
        return margin_hinge(s, pi, pair_delta[tj], lang_irrelevant[pi], cfg.alpha, cfg.margin, cfg.delta_scale)[0]

    n, epochs = len(data.examples), cfg.embed_pretrain_epochs
    return _fit_epochs(_adadelta(params, cfg), loss_of, n, cfg.batch_size, epochs, gen, "pretrain h2,pl", cfg.progress)


def pretrain_h2_traj(net: DMENetwork, data: FoldData, cfg: TrainConfig, gen: torch.Generator) -> float:
    params = [*net.traj1.parameters(), *net.traj2.parameters()]

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        pi, tj = data.examples[idx, 0], data.examples[idx, 1]
        h = net.h2_traj(data.traj)  # (P, 100): both copies of the shared branch
        s = h[data.medoid[pi]] @ h.T  # anchor τ*_i against every pool trajectory
        return margin_hinge(s, tj, data.delta[tj], data.irrelevant[pi], cfg.alpha, cfg.margin, cfg.delta_scale)[0]

    n, epochs = len(data.examples), cfg.embed_pretrain_epochs
    return _fit_epochs(_adadelta(params, cfg), loss_of, n, cfg.batch_size, epochs, gen, "pretrain h2,τ", cfg.progress)


def pretrain(net: DMENetwork, data: FoldData, cfg: TrainConfig, gen: torch.Generator) -> None:
    """Run the pre-training of ``cfg.pretrain`` ("embedding", "sda" or "none") in place."""
    if cfg.pretrain == "none":
        return
    net.train()
    pretrain_sda_first_layers(net, data, cfg, gen)
    if cfg.pretrain == "sda":
        pretrain_sda_second_layers(net, data, cfg, gen)
    else:
        pretrain_h2_pl(net, data, cfg, gen)
        pretrain_h2_traj(net, data, cfg, gen)
