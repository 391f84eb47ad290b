"""The evaluation protocol: 5-fold cross-validation by object, a seeded 10% validation hold-out, targets.

Targets ("what a pick is scored against"):
* where the dataset has an expert demonstration for a pair (synthetic; the paper's setting) — the expert;
* otherwise (the real pack has no expert demos) the **medoid protocol**: the pair's crowd demo with the least
  summed DTW-MT to the pair's other crowd demos; pairs with fewer than 2 crowd demos are not evaluated.
* ``ProtocolConfig(target="medoid")`` (``dme evaluate --target medoid``) uses the medoid protocol on every
  dataset, experts or not: synthetic data scored the way the real pack is.

The pool a method picks from is the crowd demonstrations of the training objects, validation objects
excluded (the paper's first test fold: a pool of 962). Expert demos are never in the pool or in training.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from dme.data.dataset import Dataset

TARGETS = ("auto", "medoid")


@dataclass(frozen=True)
class ProtocolConfig:
    seed: int = 0
    val_fraction: float = 0.1
    folds: tuple[int, ...] | None = None  # None: every fold of the dataset
    min_crowd_demos_for_medoid: int = 2
    target: str = "auto"  # "auto": the expert demo where there is one, else the medoid; "medoid": always the medoid

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            raise ValueError(f"unknown target {self.target!r}; choose one of {', '.join(TARGETS)}")


@dataclass(eq=False)
class FoldSplit:
    """One fold of the cross-validation. Demo "rows" index ``dataset.demos`` and ``dtw``."""

    dataset: Dataset
    fold: int
    train_objects: frozenset[str]
    val_objects: frozenset[str]
    test_objects: frozenset[str]
    pool: np.ndarray  # int64 demo rows: crowd demos of training objects (validation objects excluded)
    train_pairs: list[int]  # pair ids of training objects with at least one crowd demo
    val_pairs: list[int]
    val_targets: np.ndarray  # demo row of the target of each validation pair
    test_pairs: list[int]
    test_targets: np.ndarray
    dtw: np.ndarray  # (n_demos, n_demos) DTW-MT between every two demos of the dataset; read-only

    def demos_of(self, pair_id: int) -> np.ndarray:
        """Crowd demo rows of a pair (any object)."""
        return np.asarray(self.dataset.crowd_demos_of.get(pair_id, []), np.int64)

    def target_rows(self, pair_ids: Sequence[int]) -> np.ndarray:
        """The target demo rows of validation or test pairs of this split (``ValueError`` for any other pair)."""
        known = dict(zip(self.val_pairs, self.val_targets.tolist(), strict=True))
        known.update(zip(self.test_pairs, self.test_targets.tolist(), strict=True))
        missing = [p for p in pair_ids if p not in known]
        if missing:
            raise ValueError(f"pairs {missing[:5]} have no target in fold {self.fold} (not evaluated pairs)")
        return np.asarray([known[p] for p in pair_ids], np.int64)

    def medoid(self, rows: Sequence[int] | np.ndarray) -> int:
        """The row among ``rows`` with the least summed DTW-MT to the others (first on ties)."""
        rows = np.asarray(rows, np.int64)
        if rows.size == 0:
            raise ValueError("medoid of an empty set of demos")
        sub = self.dtw[np.ix_(rows, rows)]
        return int(rows[int(np.argmin(sub.sum(axis=1)))])


class Method(Protocol):
    """A trajectory-transfer method: fit on a split's training side, pick one pool demo per pair."""

    name: str

    def fit(self, split: FoldSplit) -> None: ...

    def predict(self, split: FoldSplit, pair_ids: Sequence[int]) -> np.ndarray:
        """Demo rows (members of ``split.pool``), one per pair id."""
        ...


def pair_target(ds: Dataset, dtw: np.ndarray, pair_id: int, min_demos: int = 2, target: str = "auto") -> int | None:
    """Target demo row of a pair: its expert demo (``target="auto"``), else the medoid of its crowd demos (None if
    too few)."""
    if target == "auto" and pair_id in ds.expert_of:
        return ds.expert_of[pair_id]
    rows = np.asarray(ds.crowd_demos_of.get(pair_id, []), np.int64)
    if rows.size < min_demos:
        return None
    sub = dtw[np.ix_(rows, rows)]
    return int(rows[int(np.argmin(sub.sum(axis=1)))])


def dataset_dtw_matrix(ds: Dataset, cache_dir: str | Path | None = None, progress: bool = True) -> np.ndarray:
    """All-pairs DTW-MT over every demo of the dataset (crowd and expert), cached on disk."""
    from dme.dtw_mt import dtw_mt_matrix

    dtw = dtw_mt_matrix([d.trajectory for d in ds.demos], cache_dir=cache_dir, progress=progress)
    dtw.setflags(write=False)
    return dtw


def make_splits(ds: Dataset, config: ProtocolConfig | None = None, dtw: np.ndarray | None = None) -> list[FoldSplit]:
    """The cross-validation folds of ``ds`` under ``config`` (seeded validation hold-out per fold)."""
    config = config or ProtocolConfig()
    if dtw is None:
        dtw = dataset_dtw_matrix(ds)
    folds = config.folds or tuple(ds.fold_numbers)
    crowd = ds.crowd_demos_of
    splits = []
    for fold in folds:
        test_objects = frozenset(ds.fold_objects(fold))
        if not test_objects:
            raise ValueError(f"{ds.name}: fold {fold} has no objects")
        rest = sorted(set(ds.folds) - test_objects)
        rng = np.random.default_rng([config.seed, fold])
        n_val = max(1, round(config.val_fraction * len(rest))) if config.val_fraction > 0 else 0
        val_objects = frozenset(rng.choice(rest, size=n_val, replace=False).tolist()) if n_val else frozenset()
        train_objects = frozenset(rest) - val_objects

        def pairs_with_demos(objects: frozenset[str]) -> list[int]:
            return [p.pair_id for p in ds.pairs if p.object_id in objects and crowd.get(p.pair_id)]

        train_pairs = pairs_with_demos(train_objects)
        pool = np.array(sorted(r for p in train_pairs for r in crowd[p]), np.int64)

        def with_targets(objects: frozenset[str]) -> tuple[list[int], np.ndarray]:
            ids, targets = [], []
            for p in ds.pairs:
                if p.object_id not in objects:
                    continue
                t = pair_target(ds, dtw, p.pair_id, config.min_crowd_demos_for_medoid, config.target)
                if t is not None:
                    ids.append(p.pair_id)
                    targets.append(t)
            return ids, np.asarray(targets, np.int64)

        val_pairs, val_targets = with_targets(val_objects)
        test_pairs, test_targets = with_targets(test_objects)
        splits.append(
            FoldSplit(
                dataset=ds,
                fold=fold,
                train_objects=train_objects,
                val_objects=val_objects,
                test_objects=test_objects,
                pool=pool,
                train_pairs=train_pairs,
                val_pairs=val_pairs,
                val_targets=val_targets,
                test_pairs=test_pairs,
                test_targets=test_targets,
                dtw=dtw,
            )
        )
    return splits
