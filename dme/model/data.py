"""The training problem of one fold as tensors: inputs, medoid anchors, relevant/irrelevant sets, Δ matrices.

For each training pair i: τ*_i = the medoid of its crowd demos (``FoldSplit.medoid``);
T_{i,S} = {τ ∈ pool : Δ(τ*_i, τ) < t_S}, T_{i,D} = {τ ∈ pool : Δ(τ*_i, τ) > t_D}. The training examples are
every (i, τ ∈ T_{i,S}).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dme.evaluation.protocol import FoldSplit
from dme.features import training_vocabulary
from dme.language import Vocabulary
from dme.model.config import TrainConfig
from dme.model.inputs import Normalization, bag_of_words, demo_encodings, raw_pc_features, resolve_pc_features


@dataclass
class FoldData:
    vocab: Vocabulary
    norm: Normalization
    train_pairs: list[int]
    pc: torch.Tensor  # (N, D_p) normalised
    bow: torch.Tensor  # (N, |V|)
    pool: np.ndarray  # (P,) demo rows
    traj: torch.Tensor  # (P, 150) normalised
    medoid: torch.Tensor  # (N,) pool index of τ*_i
    delta: torch.Tensor  # (P, P) Δ between pool demos
    relevant: torch.Tensor  # (N, P) bool
    irrelevant: torch.Tensor  # (N, P) bool
    examples: torch.Tensor  # (E, 2) (pair index, pool index of a relevant τ)
    val_pairs: list[int]
    val_pc: torch.Tensor
    val_bow: torch.Tensor
    val_delta: torch.Tensor  # (V, P) Δ(target, pool demo)

    @property
    def pair_delta(self) -> torch.Tensor:
        """(P, N): Δ(pool demo, τ*_n) — the Δ of a language l_n via its pair's medoid (pre-training stage 2)."""
        return self.delta[:, self.medoid]


def pair_inputs_for(
    split: FoldSplit, pair_ids: list[int], vocab: Vocabulary, norm: Normalization, use_scene: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    ds = split.dataset
    pc = norm.pc(raw_pc_features(ds, pair_ids, norm.pc_features, use_scene))
    bow = bag_of_words(vocab, [ds.pair_by_id[p].instruction.tokens for p in pair_ids])
    return torch.from_numpy(pc), torch.from_numpy(bow)


def build_fold_data(split: FoldSplit, cfg: TrainConfig) -> FoldData:
    ds = split.dataset
    pool = np.asarray(split.pool, np.int64)
    pool_index = {int(r): i for i, r in enumerate(pool)}
    train_pairs = [p for p in split.train_pairs if any(int(r) in pool_index for r in split.demos_of(p))]
    vocab = training_vocabulary(ds, train_pairs)
    mode = resolve_pc_features(ds, cfg.pc_features)
    pc_raw = raw_pc_features(ds, train_pairs, mode, cfg.use_scene)
    traj_raw = demo_encodings(ds)[pool]
    norm = Normalization.fit(mode, pc_raw, traj_raw, cfg.traj_standardize)
    bow = bag_of_words(vocab, [ds.pair_by_id[p].instruction.tokens for p in train_pairs])

    medoid = np.array(
        [pool_index[split.medoid([r for r in split.demos_of(p) if int(r) in pool_index])] for p in train_pairs],
        np.int64,
    )
    delta = np.asarray(split.dtw[np.ix_(pool, pool)], np.float32)
    d_med = delta[medoid]
    relevant = d_med < cfg.t_s
    irrelevant = d_med > cfg.t_d
    ex = np.argwhere(relevant)
    val_pc, val_bow = pair_inputs_for(split, list(split.val_pairs), vocab, norm, cfg.use_scene)
    val_delta = np.asarray(split.dtw[np.ix_(np.asarray(split.val_targets, np.int64), pool)], np.float32)
    return FoldData(
        vocab=vocab,
        norm=norm,
        train_pairs=train_pairs,
        pc=torch.from_numpy(norm.pc(pc_raw)),
        bow=torch.from_numpy(bow),
        pool=pool,
        traj=torch.from_numpy(norm.traj(traj_raw)),
        medoid=torch.from_numpy(medoid),
        delta=torch.from_numpy(delta),
        relevant=torch.from_numpy(relevant),
        irrelevant=torch.from_numpy(irrelevant),
        examples=torch.from_numpy(ex.astype(np.int64)),
        val_pairs=list(split.val_pairs),
        val_pc=val_pc,
        val_bow=val_bow,
        val_delta=torch.from_numpy(val_delta),
    )
