"""benchmarks/grid_ablation.py: the altered copy keeps everything but the grids, which are a permutation of the
originals (shuffle) or zeros; datasets with part point clouds are refused.

pytest tests/benchmarks/test_grid_ablation.py
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.benchmarks.conftest import load_benchmark
from tests.model.conftest import tiny_dataset

ablation = load_benchmark("grid_ablation")


def test_shuffle_permutes_the_grids_and_keeps_the_rest() -> None:
    ds = tiny_dataset()
    out = ablation.altered_grids(ds, "shuffle", seed=0)
    before = [p.grid.tobytes() for p in ds.pairs]
    after = [p.grid.tobytes() for p in out.pairs]
    assert sorted(before) == sorted(after) and before != after
    assert [(p.pair_id, p.object_id, p.instruction) for p in out.pairs] == [
        (p.pair_id, p.object_id, p.instruction) for p in ds.pairs
    ]
    assert out.demos is ds.demos and out.folds == ds.folds
    assert out.content_hash != ds.content_hash  # no cached input of the real grids is reused
    again = ablation.altered_grids(ds, "shuffle", seed=0)
    assert [p.grid.tobytes() for p in again.pairs] == after  # seeded
    assert [p.grid.tobytes() for p in ablation.altered_grids(ds, "shuffle", seed=1).pairs] != after


def test_zero_and_refusals() -> None:
    ds = tiny_dataset()
    assert all(not np.any(p.grid) for p in ablation.altered_grids(ds, "zero").pairs)
    with pytest.raises(ValueError, match="unknown mode"):
        ablation.altered_grids(ds, "blur")
    with pytest.raises(ValueError, match="only a dataset of grids"):
        ablation.altered_grids(tiny_dataset(with_parts=True), "shuffle")
