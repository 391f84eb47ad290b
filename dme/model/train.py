"""Training of DME on one fold: pre-training, then loss-augmented fine-tuning of all layers (docs/method.md §3).

    from dme.model.train import fit_dme
    trained = fit_dme(split, RunConfig())     # a TrainedModel; the command is `dme train` (dme/commands/train.py)

Fine-tuning: for each example (p_i, l_i, τ_i ∈ T_{i,S}) the most violating τ' ∈ T_{i,D} is searched over the whole
pool at once (``scores + α·s·Δ`` masked to T_{i,D}), the hinge's margin is s·Δ with s = ``train.delta_scale``
(``--set train.delta_scale=1`` gives the paper's unscaled Δ), AdaDelta updates every layer, and the evaluation with
the best validation accuracy (DTW-MT of the pick to the target < 10; ties: lower mean DTW-MT) is kept; training stops
after ``patience`` evaluations without improvement. ``train.pair_balanced`` weighs each example 1/|T_{i,S}|.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from dme.evaluation.decoding import DEFAULT_MBR_TEMPERATURE, decode
from dme.evaluation.protocol import FoldSplit
from dme.model.config import ModelConfig, RunConfig, TrainConfig
from dme.model.data import FoldData, build_fold_data
from dme.model.losses import margin_hinge
from dme.model.network import DMENetwork
from dme.model.pretrain import _adadelta, _batches, pretrain
from dme.model.trained import TrainedModel

ACCURACY_THRESHOLD = 10.0


def seed_everything(seed: int, threads: int) -> torch.Generator:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    if threads > 0:
        torch.set_num_threads(threads)
    return torch.Generator().manual_seed(seed)


def _better(a: dict[str, float], b: dict[str, float] | None) -> bool:
    if b is None:
        return True
    if np.isnan(a["val_accuracy"]):
        return a["step"] > b["step"]  # no validation: keep the last evaluation
    return (a["val_accuracy"], -a["val_dtw"]) > (b["val_accuracy"], -b["val_dtw"])


def validation_of(
    net: torch.nn.Module, data: FoldData, decoding: str = "argmax", temperature: float = DEFAULT_MBR_TEMPERATURE
) -> dict[str, float]:
    """Accuracy (%) and mean DTW-MT of the validation picks (``decoding``, see dme.evaluation.decoding) of any
    network scoring (pairs × pool)."""
    if not data.val_pairs:
        return {"val_accuracy": float("nan"), "val_dtw": float("nan")}
    net.eval()
    with torch.no_grad():
        scores = net(data.val_pc, data.val_bow, data.val_traj).numpy()
    n = scores.shape[1]
    pick = torch.from_numpy(decode(scores, data.delta[:n, :n].numpy(), decoding, temperature))
    d = data.val_delta[torch.arange(len(pick)), pick]
    return {"val_accuracy": 100.0 * float((d < ACCURACY_THRESHOLD).float().mean()), "val_dtw": float(d.mean())}


def example_weights(data: FoldData) -> torch.Tensor:
    """(E,) weights 1/|T_S,i| scaled to mean 1: every training pair weighs the same however many relevant τ it has
    (``train.pair_balanced``; without it a pair with 400 relevant pool trajectories counts 100× one with 4)."""
    pair = data.examples[:, 0]
    counts = torch.bincount(pair, minlength=len(data.pc)).to(torch.float32)
    w = 1.0 / counts[pair]
    return w * (len(w) / w.sum())


def run_fine_tuning(
    net: torch.nn.Module, data: FoldData, cfg: TrainConfig, gen: torch.Generator, desc: str = "fine-tune"
) -> tuple[list[dict[str, float]], dict[str, float]]:
    """Loss-augmented hinge over (pairs × pool) scores ``net(pc, bow, traj)``; AdaDelta on every parameter.

    Validation every ``cfg.eval_every`` steps (0: every epoch); the best evaluation's weights are restored;
    stops after ``cfg.patience`` evaluations without improvement (and at least ``cfg.min_epochs`` epochs).
    """
    opt = _adadelta(list(net.parameters()), cfg)
    history: list[dict[str, float]] = []
    best: dict[str, float] | None = None
    best_state = copy.deepcopy(net.state_dict())
    since, step, total, count = 0, 0, 0.0, 0
    steps_per_epoch = -(-len(data.examples) // cfg.batch_size)
    every = cfg.eval_every or steps_per_epoch
    bar = tqdm(total=cfg.max_epochs * steps_per_epoch, desc=desc, disable=not cfg.progress, leave=False)
    stop = False
    weights = example_weights(data) if cfg.pair_balanced else None
    for epoch in range(1, cfg.max_epochs + 1):
        for idx in _batches(len(data.examples), cfg.batch_size, gen):
            net.train()
            pi, tj = data.examples[idx, 0], data.examples[idx, 1]
            s = net(data.pc[pi], data.bow[pi], data.traj)  # (B, P)
            w = None if weights is None else weights[idx]
            loss, _ = margin_hinge(
                s, tj, data.delta[tj], data.irrelevant[pi], cfg.alpha, cfg.margin, cfg.delta_scale, w
            )
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            count += len(idx)
            step += 1
            bar.update(1)
            if step % every:
                continue
            row = {"epoch": step / steps_per_epoch, "step": float(step), "loss": total / max(count, 1)}
            row.update(validation_of(net, data, cfg.decode, cfg.mbr_temperature))
            total, count = 0.0, 0
            history.append(row)
            bar.set_postfix(
                loss=f"{row['loss']:.3f}", val_acc=f"{row['val_accuracy']:.1f}", val_dtw=f"{row['val_dtw']:.2f}"
            )
            if _better(row, best):
                best, since = row, 0
                best_state = copy.deepcopy(net.state_dict())
            else:
                since += 1
                if epoch > cfg.min_epochs and since >= cfg.patience:
                    stop = True
                    break
        if stop:
            break
    bar.close()
    net.load_state_dict(best_state)
    net.eval()
    return history, best or {}


def fine_tune(
    net: DMENetwork, data: FoldData, cfg: TrainConfig, gen: torch.Generator
) -> tuple[list[dict[str, float]], dict[str, float]]:
    return run_fine_tuning(net, data, cfg, gen, "fine-tune")


Training = Callable[[Any, FoldData, TrainConfig, torch.Generator], tuple[list[dict[str, float]], dict[str, float]]]


def fit_network(
    split: FoldSplit, config: RunConfig, make_net: Callable[[ModelConfig], Any], train: Training
) -> TrainedModel:
    """Seed, build the fold's tensors, make the network of ``config.model`` (input sizes from the data) and
    ``train(net, data, cfg, gen)`` it (returns the validation history and its best row): every method's fit."""
    t0 = time.perf_counter()
    cfg = config.train
    gen = seed_everything(cfg.seed, cfg.threads)
    data = build_fold_data(split, cfg, config.model.language)
    mcfg = replace(config.model, pc_dim=int(data.pc.shape[1]), lang_dim=int(data.bow.shape[1]))
    config = replace(config, model=mcfg)
    net = make_net(mcfg)
    history, best = train(net, data, cfg, gen)
    return TrainedModel(net, data.vocab, data.norm, config, history, best, time.perf_counter() - t0)


def _pretrain_and_fine_tune(
    net: DMENetwork, data: FoldData, cfg: TrainConfig, gen: torch.Generator
) -> tuple[list[dict[str, float]], dict[str, float]]:
    pretrain(net, data, cfg, gen)
    return fine_tune(net, data, cfg, gen)


def fit_dme(split: FoldSplit, config: RunConfig) -> TrainedModel:
    """Train the DME variant of ``config`` on the training side of ``split``."""
    return fit_network(split, config, DMENetwork, _pretrain_and_fine_tune)
