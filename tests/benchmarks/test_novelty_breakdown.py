"""benchmarks/novelty_breakdown.py: the nearest-training-pair similarities against a loop reference, and the
bucket labels (the script's whole runs, on the real pack and synthetic reports, are in docs/history/results.md).

pytest tests/benchmarks/test_novelty_breakdown.py
"""

from __future__ import annotations

import numpy as np
import pytest

from dme.evaluation.protocol import ProtocolConfig, make_splits
from dme.features import bag_of_words, coarse_grids, training_vocabulary
from tests.benchmarks.conftest import load_benchmark
from tests.model.conftest import encoding_dtw, tiny_dataset

novelty = load_benchmark("novelty_breakdown")


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return float(a @ b) / (na * nb) if na and nb else 0.0


def test_similarities_match_a_loop_over_training_pairs() -> None:
    ds = tiny_dataset()
    split = make_splits(ds, ProtocolConfig(folds=(2,)), encoding_dtw(ds))[0]
    got = novelty.nearest_training_similarity(ds, split)
    vocab = training_vocabulary(ds, split.train_pairs)
    for p in split.test_pairs:
        bow_p = bag_of_words(ds, vocab, [p])[0]
        grid_p = coarse_grids(ds, [p])[0]
        lang = max(_cos(bow_p, bag_of_words(ds, vocab, [q])[0]) for q in split.train_pairs)
        grid = max(_cos(grid_p, coarse_grids(ds, [q])[0]) for q in split.train_pairs)
        assert got[p] == pytest.approx((lang, grid), abs=1e-9)


def test_bucket_names_cover_zero_to_one() -> None:
    assert novelty.bucket_names((0.5, 0.999)) == ["[0, 0.5)", "[0.5, 0.999)", "≥ 0.999"]
