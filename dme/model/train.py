"""Training of DME on one fold: pre-training, then loss-augmented fine-tuning of all layers (method.md §3).

    dme train --dataset robobarista-derived --fold 1 --out runs/dme-fold1
    dme train --dataset synthetic --fold all --out artifacts/dme           # the deployable model
    dme train --config artifacts/dme/config.json --out artifacts/dme-again  # reproduce a checkpoint
    python -m dme.model.train --dataset robobarista-derived --fold 1 --method dme-lmnn --set train.t_s=5 --out ...

Fine-tuning: for each example (p_i, l_i, τ_i ∈ T_{i,S}) the most violating τ' ∈ T_{i,D} is searched over the whole
pool at once (``scores + α·s·Δ`` masked to T_{i,D}), the hinge's margin is s·Δ with s = ``train.delta_scale``
(``--set train.delta_scale=1`` gives the paper's unscaled Δ), AdaDelta updates every layer, and the evaluation with
the best validation accuracy (DTW-MT of the pick to the target < 10; ties: lower mean DTW-MT) is kept; training stops
after ``patience`` evaluations without improvement. ``train.pair_balanced`` weighs each example 1/|T_{i,S}|.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from dme.evaluation.decoding import DEFAULT_MBR_TEMPERATURE, decode
from dme.evaluation.protocol import FoldSplit
from dme.language import Vocabulary
from dme.model.config import RunConfig, TrainConfig
from dme.model.data import FoldData, build_fold_data
from dme.model.inputs import Normalization
from dme.model.losses import margin_hinge
from dme.model.network import DMENetwork
from dme.model.pretrain import _adadelta, _batches, pretrain

ACCURACY_THRESHOLD = 10.0


@dataclass
class TrainedModel:
    """A trained network with everything needed to build its inputs."""

    network: torch.nn.Module
    vocab: Vocabulary
    norm: Normalization
    config: RunConfig
    history: list[dict[str, float]] = field(default_factory=list)
    best: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0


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


def fit_dme(split: FoldSplit, config: RunConfig) -> TrainedModel:
    """Train the DME variant of ``config`` on the training side of ``split``."""
    t0 = time.perf_counter()
    cfg = config.train
    gen = seed_everything(cfg.seed, cfg.threads)
    data = build_fold_data(split, cfg)
    mcfg = replace(config.model, pc_dim=int(data.pc.shape[1]), lang_dim=len(data.vocab))
    config = replace(config, model=mcfg)
    net = DMENetwork(mcfg)
    pretrain(net, data, cfg, gen)
    history, best = fine_tune(net, data, cfg, gen)
    return TrainedModel(net, data.vocab, data.norm, config, history, best, time.perf_counter() - t0)


# ---- the `dme train` command ---------------------------------------------------------------------------------


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``dme train`` (the CLI may call this to build its sub-parser)."""
    parser.add_argument("--dataset", default=None, help="synthetic | robobarista-derived | robobarista")
    parser.add_argument("--data-path", default=None)
    parser.add_argument("--fold", default=None, help="a fold number, or 'all' for the deployable model")
    parser.add_argument(
        "--method", default=None, help="dme | dme-no-pretrain | dme-sda | dme-lmnn | dme-no-multiseg | sung2015 (+mbr)"
    )
    parser.add_argument("--config", default=None, help="a config.json (e.g. a checkpoint's) to start from")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="e.g. train.t_s=5")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--out", required=True, help="checkpoint directory to write")
    parser.add_argument("--no-progress", action="store_true")


def config_from_args(args: argparse.Namespace) -> RunConfig:
    from dme.model.config import config_for_method

    path = getattr(args, "config", None)
    base = RunConfig.from_json(Path(path).read_text()) if path else RunConfig()
    over: dict[str, Any] = {}
    if getattr(args, "dataset", None):
        over["dataset"] = args.dataset
    if getattr(args, "data_path", None):
        over["data_path"] = args.data_path
    fold = getattr(args, "fold", None)
    if fold is not None:
        over["fold"] = "all" if str(fold) == "all" else int(fold)
    if getattr(args, "seed", None) is not None:
        over["train.seed"] = args.seed
    if getattr(args, "no_progress", False):
        over["train.progress"] = False
    from dme.cli import parse_key_values

    over.update(parse_key_values(getattr(args, "set", []) or [], "--set"))
    method = getattr(args, "method", None)
    if method:
        return config_for_method(method, base, **over)
    return base.override(**over) if over else base


def train_cli(args: argparse.Namespace) -> int:
    """``dme train``: train on a fold's training side (or every object with ``--fold all``), write a checkpoint."""
    from dme.data import load_dataset
    from dme.model.checkpoint import save_checkpoint
    from dme.model.method import fit_split, split_for_training

    config = config_from_args(args)
    ds = load_dataset(config.dataset, config.data_path, **config.dataset_options)
    split = split_for_training(ds, config.fold, seed=config.train.seed)
    trained = fit_split(split, config)
    metrics = {**trained.best, "train_seconds": trained.seconds}
    path = save_checkpoint(args.out, trained, dataset=ds, fold=config.fold, metrics=metrics)
    print(json.dumps({"checkpoint": str(path), **metrics}, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``dme train`` entry point (the CLI delegates its remaining argv here)."""
    parser = argparse.ArgumentParser(
        prog="dme train", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    add_train_arguments(parser)
    return train_cli(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
