"""The training problem of one fold as tensors: inputs, medoid anchors, relevant/irrelevant sets, Δ matrices.

For each training pair i: τ*_i = the medoid of its crowd demos (``FoldSplit.medoid``);
T_{i,S} = {τ ∈ pool : Δ(τ*_i, τ) < t_S}, T_{i,D} = {τ ∈ pool : Δ(τ*_i, τ) > t_D}. The training examples are
every (i, τ ∈ T_{i,S}).

Multiple segmentations (``train.multiple_segmentations``; docs/method.md §3, :mod:`dme.segmentation.multiple`): when on,
each training pair whose part has a matching scene candidate (IoU ≥ 0.5) gets a second pair — the candidate's
points in the candidate's frame, the same instruction, its crowd demos re-expressed in that frame — appended after
the original pairs; those re-expressed demos are appended to the training pool (so they take part in T_S, T_D and
the most-violating search), and every candidate of the training scenes joins the SDA pre-training of the
point-cloud first layer (``FoldData.pc_pretrain``). Only the split's *training* objects contribute; validation
picks from the split's own pool (``FoldData.val_traj``), and test pairs never see an extra pair. The τ* of an extra
pair is the medoid of its own re-expressed demos (DTW-MT compares trajectories in one frame and is unchanged by the
same rigid motion of both, so this is its origin pair's τ* re-expressed). Off: the exact old code path.

    from dme.model.data import build_fold_data
    data = build_fold_data(split, RunConfig().train)     # multiple segmentations "auto": on for synthetic data
    data.extra_pairs, data.extra_origin                  # the fold's second segmentations (ids → original pair)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from dme.data.dataset import Dataset
from dme.data.types import Instruction
from dme.evaluation.protocol import FoldSplit
from dme.features import training_vocabulary
from dme.language import Vocabulary
from dme.model.config import TrainConfig
from dme.model.inputs import (
    Normalization,
    demo_encodings,
    instruction_inputs,
    raw_pc_features,
    resolve_pc_features,
)

if TYPE_CHECKING:  # the segmentation stack (Open3D) is imported only when multiple segmentations are on
    from dme.segmentation.multiple import MultipleSegmentations


@dataclass
class FoldData:
    vocab: Vocabulary
    norm: Normalization
    train_pairs: list[int]  # original training pairs, then the extra pairs (multiple segmentations)
    pc: torch.Tensor  # (N, D_p) normalised
    bow: torch.Tensor  # (N, lang_dim) language inputs: bag of words, sentence embedding or both (model.language)
    pool: np.ndarray  # (P,) demo rows; rows ≥ len(dataset.demos) are extra demos (see ``extra_demo_rows``)
    traj: torch.Tensor  # (P, 150) normalised
    medoid: torch.Tensor  # (N,) pool index of τ*_i
    delta: torch.Tensor  # (P, P) Δ between pool demos
    relevant: torch.Tensor  # (N, P) bool
    irrelevant: torch.Tensor  # (N, P) bool
    examples: torch.Tensor  # (E, 2) (pair index, pool index of a relevant τ)
    val_pairs: list[int]
    val_pc: torch.Tensor
    val_bow: torch.Tensor
    val_delta: torch.Tensor  # (V, P_val) Δ(target, demo of the split's pool)
    val_traj: torch.Tensor  # (P_val, 150) the split's own pool (never extra demos): what validation picks from
    pc_pretrain: torch.Tensor  # (N + C, D_p) SDA pre-training inputs of pc1: the pairs' and the candidates' grids
    extra_pairs: list[int] = field(default_factory=list)  # ids of the extra pairs (a suffix of train_pairs)
    extra_origin: dict[int, int] = field(default_factory=dict)  # extra pair id → original pair id
    n_candidates: int = 0  # candidate grids in pc_pretrain (after the N pair rows)

    @property
    def pair_delta(self) -> torch.Tensor:
        """(P, N): Δ(pool demo, τ*_n) — the Δ of a language l_n via its pair's medoid (pre-training stage 2)."""
        return self.delta[:, self.medoid]


def pair_inputs_for(
    split: FoldSplit,
    pair_ids: list[int],
    vocab: Vocabulary,
    norm: Normalization,
    use_scene: bool,
    language: str = "bow",
) -> tuple[torch.Tensor, torch.Tensor]:
    """(point-cloud, language) network inputs of dataset pairs; ``language`` is the model's ``model.language``."""
    ds = split.dataset
    pc = norm.pc(raw_pc_features(ds, pair_ids, norm.pc_features, use_scene))
    bow = instruction_inputs(vocab, language, [ds.pair_by_id[p].instruction for p in pair_ids])
    return torch.from_numpy(pc), torch.from_numpy(bow)


# ---- multiple segmentations ---------------------------------------------------------------------------------


def has_labelled_scenes(ds: Dataset) -> bool:
    """Whether some pair with part points has a scene naming its part (what multiple segmentations need)."""
    return any(
        p.part is not None
        and p.object_id in ds.scenes
        and (p.part_name or p.part.name) in ds.scenes[p.object_id].part_names
        for p in ds.pairs
    )


def multiple_segmentations_on(ds: Dataset, cfg: TrainConfig) -> bool:
    """``train.multiple_segmentations`` resolved for ``ds`` ("auto": on exactly when it has labelled scenes)."""
    flag = cfg.multiple_segmentations
    if flag == "auto":
        return has_labelled_scenes(ds)
    if flag and not has_labelled_scenes(ds):
        raise ValueError(f"train.multiple_segmentations: {ds.name} has no labelled scenes to segment")
    return bool(flag)


@dataclass(eq=False)
class DatasetExtras:
    """The multiple segmentations of a whole dataset (every object with a scene) and their Δ; a fold keeps its
    training objects' rows. Built once per dataset and process (the segmentation and the DTW-MT are cached on disk).
    """

    ms: MultipleSegmentations  # of every object with a scene
    pair_of_demo: np.ndarray  # (E,) index into ms.extra_pairs of each extra demo
    crowd_rows: np.ndarray  # (K,) dataset demo rows of the crowd demos (the columns of ``cross``)
    cross: np.ndarray  # (E, K) DTW-MT(extra demo, crowd demo)
    among: np.ndarray  # (E, E) DTW-MT between extra demos
    encodings: np.ndarray  # (E, 150)
    _pc: dict[tuple[str, bool], np.ndarray] = field(default_factory=dict)
    _cand: dict[tuple[str, bool], np.ndarray] = field(default_factory=dict)

    def pair_features(self, ds: Dataset, mode: str, use_scene: bool) -> np.ndarray:
        """(n_extra_pairs, D_p) raw inputs of the extra pairs, built like a training pair's
        (:func:`dme.model.inputs.raw_pc_feature`; the scene's other points = all but the candidate's rows)."""
        from dme.model.inputs import raw_pc_feature
        from dme.segmentation.multiple import candidate_input

        key = (mode, use_scene)
        if key not in self._pc:
            ms = self.ms
            rows = []
            for p in ms.extra_pairs:
                if mode == "coarse":
                    rows.append(raw_pc_feature(None, p, mode, use_scene))
                else:
                    scene = ds.scenes.get(p.object_id) if use_scene else None
                    rows.append(candidate_input(p.part.points, p.part.frame, scene, ms.extra_indices[p.pair_id]))
            dim = 1000 if mode == "coarse" else 2000
            self._pc[key] = np.stack(rows).astype(np.float32) if rows else np.zeros((0, dim), np.float32)
        return self._pc[key]

    def candidate_features(self, ds: Dataset, mode: str, use_scene: bool, progress: bool = False) -> np.ndarray:
        """(C, D_p) inputs of every candidate: compact grids (its scene as context when ``use_scene``) or, in
        ``coarse`` mode, the 10³ grid of its points."""
        key = (mode, use_scene)
        if key not in self._cand:
            if mode == "coarse":
                from dme.grids import coarse_grid

                pts = self.ms.candidate_points
                grids = [coarse_grid(p).reshape(-1) for p in pts]
                self._cand[key] = np.stack(grids).astype(np.float32) if grids else np.zeros((0, 1000), np.float32)
            else:
                self._cand[key] = _cached_grids(ds, self.ms, use_scene, progress)
        return self._cand[key]


def _cached_grids(ds: Dataset, ms: MultipleSegmentations, use_scene: bool, progress: bool) -> np.ndarray:
    """``ms.pretraining_grids`` (~0.1 s of CPU a candidate) cached as .npy beside the segmentation cache, keyed by
    the segmentation, ``use_scene`` and the source of the grid code."""
    import hashlib
    import os
    import tempfile
    from pathlib import Path

    import dme.grids
    from dme.segmentation.candidates import SegmentationConfig
    from dme.segmentation.multiple import cache_key, default_cache_dir

    h = hashlib.sha256(f"{cache_key(ds, SegmentationConfig())}|{use_scene}|{len(ms.candidate_points)}".encode())
    for src in sorted(Path(str(dme.grids.__file__)).parent.glob("grids*.py")):  # the grid code, whatever its layout
        h.update(src.read_bytes())
    path = default_cache_dir() / f"grids-{h.hexdigest()}.npy"
    if path.is_file():
        try:
            arr = np.load(path, allow_pickle=False)
            if arr.shape == (len(ms.candidate_points), 2000):
                return arr
        except (OSError, ValueError):
            pass
    arr = ms.pretraining_grids(ds, with_scene=use_scene, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "wb") as f:
        np.save(f, arr, allow_pickle=False)
    os.replace(tmp, path)
    return arr


_EXTRAS: dict[str, DatasetExtras] = {}


def dataset_extras(ds: Dataset, progress: bool = True) -> DatasetExtras:
    """:class:`DatasetExtras` of ``ds`` (memoised per dataset content; segmentation and DTW-MT cached on disk)."""
    from dme.dtw_mt import dtw_mt_cross, dtw_mt_matrix
    from dme.segmentation.multiple import cached_multiple_segmentations
    from dme.trajectory import encode_batch

    key = ds.content_hash
    if key in _EXTRAS:
        return _EXTRAS[key]
    ms = cached_multiple_segmentations(ds, progress=progress)
    index = {p.pair_id: i for i, p in enumerate(ms.extra_pairs)}
    pair_of_demo = np.array([index[d.pair_id] for d in ms.extra_demos], np.int64)
    crowd_rows = np.array([i for i, d in enumerate(ds.demos) if not d.expert], np.int64)
    trajs = [d.trajectory for d in ms.extra_demos]
    crowd = [ds.demos[int(i)].trajectory for i in crowd_rows]
    cross = dtw_mt_cross(trajs, crowd, progress=progress)
    among = dtw_mt_matrix(trajs, progress=progress)
    enc = encode_batch(trajs) if trajs else np.zeros((0, 150), np.float32)
    out = DatasetExtras(ms, pair_of_demo, crowd_rows, cross, among, np.asarray(enc, np.float32))
    _EXTRAS[key] = out
    return out


@dataclass(frozen=True)
class _FoldExtras:
    pair_ids: list[int]  # extra pair ids of the fold's training pairs (with at least one extra demo)
    origin: dict[int, int]
    pc_raw: np.ndarray  # (n, D_p)
    instructions: list[Instruction]
    demo_index: np.ndarray  # (e,) indices into the dataset's extra demos
    cand_raw: np.ndarray  # (C, 2000) candidates of the fold's training scenes


def _fold_extras(
    split: FoldSplit, cfg: TrainConfig, mode: str, train_pairs: list[int]
) -> tuple[_FoldExtras, DatasetExtras]:
    ds = split.dataset
    ex = dataset_extras(ds, cfg.progress)
    ms = ex.ms
    allowed = set(train_pairs)
    train_objects = split.train_objects
    sel = [i for i, p in enumerate(ms.extra_pairs) if p.object_id in train_objects and ms.origin[p.pair_id] in allowed]
    chosen = set(sel)
    demo_index = np.array([k for k, i in enumerate(ex.pair_of_demo.tolist()) if i in chosen], np.int64)
    with_demos = sorted(set(ex.pair_of_demo[demo_index].tolist()))
    pairs = [ms.extra_pairs[i] for i in with_demos]
    pc_all = ex.pair_features(ds, mode, cfg.use_scene)
    cand_sel = [i for i, o in enumerate(ms.candidate_objects) if o in train_objects]
    cand_raw = ex.candidate_features(ds, mode, cfg.use_scene, cfg.progress)[cand_sel]
    fx = _FoldExtras(
        pair_ids=[p.pair_id for p in pairs],
        origin={p.pair_id: ms.origin[p.pair_id] for p in pairs},
        pc_raw=pc_all[with_demos] if with_demos else np.zeros((0, pc_all.shape[1]), np.float32),
        instructions=[p.instruction for p in pairs],
        demo_index=demo_index,
        cand_raw=np.asarray(cand_raw, np.float32),
    )
    return fx, ex


def _medoid_index(sub: np.ndarray) -> int:
    """The row with the least summed Δ to the others (first on ties; ``FoldSplit.medoid``'s rule)."""
    return int(np.argmin(sub.sum(axis=1)))


def build_fold_data(split: FoldSplit, cfg: TrainConfig, language: str = "bow") -> FoldData:
    """The fold's tensors; ``language`` (``model.language``) says what the language inputs are."""
    ds = split.dataset
    pool = np.asarray(split.pool, np.int64)
    pool_index = {int(r): i for i, r in enumerate(pool)}
    train_pairs = [p for p in split.train_pairs if any(int(r) in pool_index for r in split.demos_of(p))]
    vocab = training_vocabulary(ds, train_pairs)  # extra pairs repeat these instructions: the same vocabulary
    mode = resolve_pc_features(ds, cfg.pc_features)
    pc_raw = raw_pc_features(ds, train_pairs, mode, cfg.use_scene)
    traj_raw = demo_encodings(ds)[pool]
    instructions = [ds.pair_by_id[p].instruction for p in train_pairs]
    medoid = np.array(
        [pool_index[split.medoid([r for r in split.demos_of(p) if int(r) in pool_index])] for p in train_pairs],
        np.int64,
    )
    delta = np.asarray(split.dtw[np.ix_(pool, pool)], np.float32)
    n_val_pool = len(pool)
    extra_pairs: list[int] = []
    extra_origin: dict[int, int] = {}
    cand_raw = np.zeros((0, pc_raw.shape[1]), np.float32)
    if multiple_segmentations_on(ds, cfg):
        fx, ex = _fold_extras(split, cfg, mode, train_pairs)
        extra_pairs, extra_origin = fx.pair_ids, fx.origin
        col = {int(r): k for k, r in enumerate(ex.crowd_rows)}
        cols = np.array([col[int(r)] for r in pool], np.int64)
        e = fx.demo_index
        cross = np.asarray(ex.cross[np.ix_(e, cols)], np.float32)  # (e, P)
        among = np.asarray(ex.among[np.ix_(e, e)], np.float32)
        delta = np.block([[delta, cross.T], [cross, among]])
        owner = ex.pair_of_demo[e]
        index_of = {p.pair_id: i for i, p in enumerate(ex.ms.extra_pairs)}
        extra_medoids = []
        for pid in fx.pair_ids:
            mine = np.flatnonzero(owner == index_of[pid])
            extra_medoids.append(n_val_pool + int(mine[_medoid_index(among[np.ix_(mine, mine)])]))
        medoid = np.concatenate([medoid, np.asarray(extra_medoids, np.int64)])
        pool = np.concatenate([pool, len(ds.demos) + e])
        pc_raw = np.concatenate([pc_raw, fx.pc_raw]).astype(np.float32)
        traj_raw = np.concatenate([traj_raw, ex.encodings[e]]).astype(np.float32)
        instructions = instructions + fx.instructions
        train_pairs = train_pairs + fx.pair_ids
        cand_raw = fx.cand_raw
    norm = Normalization.fit(mode, pc_raw, traj_raw, cfg.traj_standardize, cfg.pc_norm)
    bow = instruction_inputs(vocab, language, instructions)
    d_med = delta[medoid]
    relevant = d_med < cfg.t_s
    irrelevant = d_med > cfg.t_d
    ex_rows = np.argwhere(relevant)
    val_pc, val_bow = pair_inputs_for(split, list(split.val_pairs), vocab, norm, cfg.use_scene, language)
    val_pool = np.asarray(split.pool, np.int64)
    val_delta = np.asarray(split.dtw[np.ix_(np.asarray(split.val_targets, np.int64), val_pool)], np.float32)
    pc = torch.from_numpy(norm.pc(pc_raw))
    traj = torch.from_numpy(norm.traj(traj_raw))
    pc_pretrain = torch.cat([pc, torch.from_numpy(norm.pc(cand_raw))]) if len(cand_raw) else pc
    return FoldData(
        vocab=vocab,
        norm=norm,
        train_pairs=train_pairs,
        pc=pc,
        bow=torch.from_numpy(bow),
        pool=pool,
        traj=traj,
        medoid=torch.from_numpy(medoid),
        delta=torch.from_numpy(delta),
        relevant=torch.from_numpy(relevant),
        irrelevant=torch.from_numpy(irrelevant),
        examples=torch.from_numpy(ex_rows.astype(np.int64)),
        val_pairs=list(split.val_pairs),
        val_pc=val_pc,
        val_bow=val_bow,
        val_delta=torch.from_numpy(val_delta),
        val_traj=traj[:n_val_pool],
        pc_pretrain=pc_pretrain,
        extra_pairs=extra_pairs,
        extra_origin=extra_origin,
        n_candidates=len(cand_raw),
    )
