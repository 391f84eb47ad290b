"""The DME variants and the Sung et al. 2015-style model as harness methods (``fit(split)``, ``predict``).

    from dme.model.method import make_method
    m = make_method("dme")                   # or dme-no-pretrain, dme-sda, dme-lmnn, dme-no-multiseg, sung2015
    m = make_method("dme+mbr")               # any of them with consensus decoding (train.decode="mbr")
    m = make_method("dme", **{"train.t_s": 5.0, "train.max_epochs": 10})
    m.fit(split); rows = m.predict(split, split.test_pairs)  # pool demo rows, argmax similarity

``predict`` embeds the split's pool trajectories and picks, per pair, the pool demo with the highest similarity
(``train.decode="argmax"``, the paper) or the consensus pick of the ranking (``"mbr"``, dme.evaluation.decoding).
With ``train.lang_fusion`` the scores are first fused with the language similarity of each pool demo's instruction
to the query (:mod:`dme.evaluation.fusion`); ``"auto"`` chooses the weight on the split's validation objects after
training (:attr:`DMEMethod.fusion_weight`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from dme.data.dataset import Dataset
from dme.evaluation.decoding import decode
from dme.evaluation.fusion import AUTO_WEIGHTS, fuse, language_vectors
from dme.evaluation.protocol import FoldSplit, ProtocolConfig, dataset_dtw_matrix, pair_target
from dme.evaluation.run import ACCURACY_THRESHOLD
from dme.model.config import METHOD_VARIANTS, RunConfig, config_for_method
from dme.model.data import pair_inputs_for
from dme.model.inputs import demo_encodings
from dme.model.train import fit_dme
from dme.model.trained import TrainedModel

METHOD_NAMES = (*METHOD_VARIANTS, "sung2015")  # each also with the suffix "+mbr"


def fit_split(split: FoldSplit, config: RunConfig) -> TrainedModel:
    """Train the method named by ``config.method`` on ``split``."""
    if config.method == "sung2015":
        from dme.model.sung2015 import fit_sung2015

        return fit_sung2015(split, config)
    return fit_dme(split, config)


@dataclass
class DMEMethod:
    """A harness method around one :class:`RunConfig` (the ``method`` field picks DME variant or sung2015)."""

    config: RunConfig
    name: str = ""
    trained: TrainedModel | None = field(default=None, repr=False)
    fusion_weight: float = 0.0  # the language-fusion weight in use (train.lang_fusion, or chosen by "auto")

    def __post_init__(self) -> None:
        self.name = self.name or self.config.method

    def named(self, name: str) -> DMEMethod:
        """This method under another row name (``dme evaluate`` names a row with settings by its spec)."""
        self.name = name
        return self

    def fit(self, split: FoldSplit) -> None:
        self.trained = fit_split(split, self.config)
        weight = self.config.train.lang_fusion
        self.fusion_weight = self.choose_fusion(split) if weight == "auto" else float(weight)

    def chosen_settings(self) -> dict[str, float]:
        """What this fold chose on its validation objects (recorded per fold in the report)."""
        return {"train.lang_fusion": self.fusion_weight} if self.config.train.lang_fusion == "auto" else {}

    def language_similarities(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        """(len(pair_ids), len(split.pool)) language similarity (``train.fusion_language``, over the training
        vocabulary) of each pair's instruction to each pool demo's instruction."""
        if self.trained is None:
            raise RuntimeError(f"{self.name}: language_similarities() before fit()")
        from dme.language_encoder import instruction_text

        ds, language = split.dataset, self.config.train.fusion_language
        pool_pairs = [ds.demos[int(r)].pair_id for r in split.pool]
        unique = sorted(set(pool_pairs))
        column = {p: i for i, p in enumerate(unique)}

        def vectors(ids: Sequence[int]) -> np.ndarray:
            instr = [ds.pair_by_id[p].instruction for p in ids]
            texts = [instruction_text(i) for i in instr] if language != "bow" else None
            return language_vectors(self.trained.vocab, language, [i.tokens for i in instr], texts)  # type: ignore[union-attr]

        sims = vectors(list(pair_ids)) @ vectors(unique).T
        return sims[:, [column[p] for p in pool_pairs]]

    def choose_fusion(self, split: FoldSplit) -> float:
        """The weight of :data:`~dme.evaluation.fusion.AUTO_WEIGHTS` with the best accuracy (DTW-MT < 10, then
        the lower mean DTW-MT, then the smaller weight) on the split's validation pairs; 0 without any."""
        if not split.val_pairs:
            return 0.0
        s = self.scores(split, split.val_pairs)
        lang = self.language_similarities(split, split.val_pairs)
        best: tuple[float, float, float] | None = None
        for w in AUTO_WEIGHTS:
            d = split.dtw[split.val_targets, self._decode(split, fuse(s, lang, w))]
            key = (-float(np.mean(d < ACCURACY_THRESHOLD)), float(d.mean()), w)
            best = key if best is None or key < best else best
        assert best is not None
        return best[2]

    def _decode(self, split: FoldSplit, s: np.ndarray) -> np.ndarray:
        """Pool demo rows of the decoding of scores ``s`` (Q, len(pool))."""
        pool = np.asarray(split.pool, np.int64)
        cfg = self.config.train
        if cfg.decode == "argmax":
            return pool[np.argmax(s, axis=1)]
        return pool[decode(s, split.dtw[np.ix_(pool, pool)], cfg.decode, cfg.mbr_temperature)]

    def scores(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        """(len(pair_ids), len(split.pool)) similarities (DME) or scores (sung2015)."""
        if self.trained is None:
            raise RuntimeError(f"{self.name}: predict() before fit()")
        t = self.trained
        pc, bow = pair_inputs_for(
            split, list(pair_ids), t.vocab, t.norm, t.config.train.use_scene, t.config.model.language
        )
        traj = torch.from_numpy(t.norm.traj(demo_encodings(split.dataset)[np.asarray(split.pool, np.int64)]))
        t.network.eval()
        with torch.no_grad():
            return t.network(pc, bow, traj).numpy()

    def predict(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        if len(pair_ids) == 0:
            return np.zeros(0, np.int64)
        s = self.scores(split, pair_ids)
        if self.fusion_weight > 0:
            s = fuse(s, self.language_similarities(split, pair_ids), self.fusion_weight)
        return self._decode(split, s)


def make_method(name: str, **overrides: Any) -> DMEMethod:
    """A harness method: ``name`` ∈ dme, dme-no-pretrain, dme-sda, dme-lmnn, dme-no-multiseg, sung2015;
    ``overrides`` are dotted config keys (``**{"train.t_s": 5.0}``) or, for convenience, bare
    TrainConfig/ModelConfig field names (``seed=1``, ``max_epochs=10``, ``progress=False``)."""
    base = RunConfig()
    dotted: dict[str, Any] = {}
    train_fields = set(base.train.__dataclass_fields__)
    model_fields = set(base.model.__dataclass_fields__)
    for k, v in overrides.items():
        if "." in k or k in base.__dataclass_fields__:
            dotted[k] = v
        elif k in train_fields:
            dotted[f"train.{k}"] = v
        elif k in model_fields:
            dotted[f"model.{k}"] = v
        else:
            raise KeyError(f"unknown override {k!r} for method {name!r}")
    return DMEMethod(config_for_method(name, base, **dotted), name=name)


def split_for_training(ds: Dataset, fold: int | str, seed: int = 0, val_fraction: float = 0.1) -> FoldSplit:
    """A fold's split (``fold`` a number), or with ``fold="all"`` a split over every object: a seeded
    ``val_fraction`` of the objects held out for early stopping, no test objects (the deployable model)."""
    from dme.evaluation.protocol import make_splits

    dtw = dataset_dtw_matrix(ds)
    if str(fold) != "all":
        return make_splits(ds, ProtocolConfig(seed=seed, val_fraction=val_fraction, folds=(int(fold),)), dtw)[0]
    rng = np.random.default_rng([seed, 0])
    objects = sorted(ds.folds)
    n_val = max(1, round(val_fraction * len(objects)))
    val = frozenset(rng.choice(objects, size=n_val, replace=False).tolist())
    train = frozenset(objects) - val
    crowd = ds.crowd_demos_of
    train_pairs = [p.pair_id for p in ds.pairs if p.object_id in train and crowd.get(p.pair_id)]
    pool = np.array(sorted(r for p in train_pairs for r in crowd[p]), np.int64)
    val_pairs, val_targets = [], []
    for p in ds.pairs:
        if p.object_id in val:
            t = pair_target(ds, dtw, p.pair_id)
            if t is not None:
                val_pairs.append(p.pair_id)
                val_targets.append(t)
    return FoldSplit(
        dataset=ds,
        fold=0,
        train_objects=train,
        val_objects=val,
        test_objects=frozenset(),
        pool=pool,
        train_pairs=train_pairs,
        val_pairs=val_pairs,
        val_targets=np.asarray(val_targets, np.int64),
        test_pairs=[],
        test_targets=np.zeros(0, np.int64),
        dtw=dtw,
    )
