"""The :class:`Dataset` every loader returns (the loaders: :mod:`dme.data.loading`).

A :class:`Dataset` is a plain container: objects with their fold, (part, instruction) pairs, crowd
demonstrations (and expert ones where known), manuals and — for synthetic data — full scenes.
"""

from __future__ import annotations

import hashlib
from collections import defaultdict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from dme.data.types import DataError, Demonstration, Manual, Pair, Scene, check_unique


@dataclass(eq=False)
class Dataset:
    name: str
    folds: dict[str, int]  # object id -> fold 1..5
    pairs: list[Pair]
    demos: list[Demonstration]  # crowd demonstrations followed by expert ones (``expert=True``)
    manuals: list[Manual] = field(default_factory=list)
    scenes: dict[str, Scene] = field(default_factory=dict)
    description: str = ""
    extras: dict[str, object] = field(default_factory=dict)  # loader-specific metadata (see each loader)

    def __post_init__(self) -> None:
        check_unique([p.pair_id for p in self.pairs], f"{self.name}: pairs")
        check_unique([d.demo_id for d in self.demos], f"{self.name}: demos")
        pair_ids = {p.pair_id for p in self.pairs}
        for p in self.pairs:
            if p.object_id not in self.folds:
                raise DataError(f"{self.name}: pair {p.pair_id} belongs to object {p.object_id!r} with no fold")
        for d in self.demos:
            if d.pair_id not in pair_ids:
                raise DataError(f"{self.name}: demo {d.demo_id!r} refers to unknown pair {d.pair_id}")

    # ---- look-ups -------------------------------------------------------------------------------------
    @property
    def objects(self) -> list[str]:
        return sorted(self.folds)

    @cached_property
    def pair_by_id(self) -> dict[int, Pair]:
        return {p.pair_id: p for p in self.pairs}

    @cached_property
    def demo_index(self) -> dict[str, int]:
        """demo id → row in ``demos`` (and in the all-pairs DTW-MT matrix)."""
        return {d.demo_id: i for i, d in enumerate(self.demos)}

    @cached_property
    def crowd_demos_of(self) -> dict[int, list[int]]:
        """pair id → indices into ``demos`` of its crowd (non-expert) demonstrations."""
        out: dict[int, list[int]] = defaultdict(list)
        for i, d in enumerate(self.demos):
            if not d.expert:
                out[d.pair_id].append(i)
        return dict(out)

    @cached_property
    def expert_of(self) -> dict[int, int]:
        """pair id → index into ``demos`` of its expert demonstration (empty on the real pack)."""
        return {d.pair_id: i for i, d in enumerate(self.demos) if d.expert}

    def pairs_of_objects(self, objects: set[str]) -> list[Pair]:
        return [p for p in self.pairs if p.object_id in objects]

    def fold_objects(self, fold: int) -> set[str]:
        return {o for o, f in self.folds.items() if f == fold}

    @property
    def fold_numbers(self) -> list[int]:
        return sorted(set(self.folds.values()))

    # ---- identity -------------------------------------------------------------------------------------
    @cached_property
    def content_hash(self) -> str:
        """sha256 over folds, pairs (ids, objects, tokens, grids/points) and every trajectory: a cache key."""
        h = hashlib.sha256(self.name.encode())
        for o in self.objects:
            h.update(f"{o}:{self.folds[o]};".encode())
        for p in self.pairs:
            h.update(f"{p.pair_id}|{p.object_id}|{' '.join(p.instruction.tokens)}|".encode())
            if p.grid is not None:
                h.update(np.ascontiguousarray(p.grid).tobytes())
            if p.part is not None:
                h.update(np.ascontiguousarray(p.part.points).tobytes())
        for d in self.demos:
            h.update(f"{d.demo_id}|{d.pair_id}|{int(d.expert)}|".encode())
            h.update(d.trajectory.fingerprint())
        return h.hexdigest()

    def summary(self) -> dict[str, int | str]:
        return {
            "name": self.name,
            "objects": len(self.folds),
            "pairs": len(self.pairs),
            "crowd_demos": sum(not d.expert for d in self.demos),
            "expert_demos": sum(d.expert for d in self.demos),
            "manuals": len(self.manuals),
            "scenes": len(self.scenes),
        }
