"""Consensus (minimum-Bayes-risk) decoding against a slow, obvious reference.

pytest tests/evaluation/test_decoding.py
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dme.evaluation.baselines import NearestNeighbourMethod, make_baseline
from dme.evaluation.decoding import decode, mbr_pick, mbr_weights
from dme.evaluation.protocol import ProtocolConfig, make_splits
from dme.evaluation.report import markdown_table
from dme.evaluation.run import evaluate
from tests.evaluation.test_harness import tiny_dataset


def _reference_pick(scores: list[float], dtw: np.ndarray, t: float) -> int:
    """Loops: standardise, softmax, expected DTW-MT of each candidate, first minimum."""
    n = len(scores)
    mean = sum(scores) / n
    std = math.sqrt(sum((s - mean) ** 2 for s in scores) / n) or 1.0
    e = [math.exp((s - mean) / std / t) for s in scores]
    w = [x / sum(e) for x in e]
    risk = [sum(w[k] * dtw[k, j] for k in range(n)) for j in range(n)]
    return min(range(n), key=lambda j: (risk[j], j))


def _random_dtw(rng: np.random.Generator, n: int) -> np.ndarray:
    x = rng.normal(size=(n, 3))
    return np.linalg.norm(x[:, None] - x[None], axis=-1) * 10


@pytest.mark.parametrize("t", [0.1, 0.25, 1.0, 5.0])
def test_mbr_matches_the_loop_reference(t: float) -> None:
    rng = np.random.default_rng(3)
    dtw = _random_dtw(rng, 40)
    scores = rng.normal(size=(25, 40))
    got = mbr_pick(scores, dtw, t)
    assert got.tolist() == [_reference_pick(row.tolist(), dtw, t) for row in scores]
    w = mbr_weights(scores, t)
    assert np.allclose(w.sum(axis=1), 1.0) and (w >= 0).all()


def test_limits_argmax_and_medoid() -> None:
    rng = np.random.default_rng(4)
    dtw = _random_dtw(rng, 30)
    scores = rng.normal(size=(10, 30))
    # T → 0: all weight on the best-scoring trajectory, whose own DTW-MT is 0 → the argmax
    assert mbr_pick(scores, dtw, 1e-3).tolist() == np.argmax(scores, axis=1).tolist()
    assert decode(scores, dtw, "argmax").tolist() == np.argmax(scores, axis=1).tolist()
    # a ranking that says nothing (constant scores) or a huge T: the medoid of the whole library
    medoid = int(np.argmin(dtw.sum(axis=1)))
    assert mbr_pick(np.zeros((2, 30)), dtw, 0.25).tolist() == [medoid, medoid]
    assert mbr_pick(scores, dtw, 1e6).tolist() == [medoid] * 10
    # scale-free: the weights depend on standardised scores only
    assert mbr_pick(scores * 7 + 3, dtw, 0.25).tolist() == mbr_pick(scores, dtw, 0.25).tolist()


def test_mbr_prefers_the_centre_of_a_right_neighbourhood_to_its_outlier() -> None:
    # trajectories 0-3 form a tight cluster, 4 is far from everything; 4 scores highest by a hair
    pts = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [30, 30], [60, 0]], float)
    dtw = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    scores = np.array([[2.0, 2.0, 2.0, 2.0, 2.1, -5.0]])
    assert decode(scores, dtw, "argmax").tolist() == [4]
    assert decode(scores, dtw, "mbr", 0.5)[0] in (0, 1, 2, 3)


def test_bad_arguments_say_what_is_wrong() -> None:
    with pytest.raises(ValueError, match="temperature"):
        mbr_weights(np.zeros((1, 3)), 0.0)
    with pytest.raises(ValueError, match="DTW-MT matrix"):
        mbr_pick(np.zeros((1, 3)), np.zeros((4, 4)))
    with pytest.raises(ValueError, match="unknown decoding"):
        decode(np.zeros((1, 3)), np.zeros((3, 3)), "beam")


def test_nearest_neighbour_mbr_scores_and_rows() -> None:
    ds, dtw = tiny_dataset()
    split = make_splits(ds, ProtocolConfig(), dtw)[0]
    m = make_baseline("lang-grid-nn+mbr")
    assert isinstance(m, NearestNeighbourMethod) and m.name == "lang-grid-nn+mbr" and m.decode == "mbr"
    m.fit(split)
    s = m.scores(split, split.test_pairs)
    assert s.shape == (len(split.test_pairs), len(split.pool))
    sim = m.similarity(split, split.test_pairs)  # every demo carries its pair's similarity
    col = {p: i for i, p in enumerate(m._train_pairs)}
    for j, r in enumerate(split.pool):
        assert np.array_equal(s[:, j], sim[:, col[ds.demos[int(r)].pair_id]])
    res = evaluate(ds, [make_baseline("lang-grid-nn"), m], ProtocolConfig(), dtw, False)
    assert set(res.methods) == {"lang-grid-nn", "lang-grid-nn+mbr"}
    # the motion is in words and shape: the consensus over same-motion neighbours is right everywhere too
    assert res.methods["lang-grid-nn+mbr"].aggregate("accuracy")[0] == 100.0
    table = markdown_table(res)
    assert table.index("| lang-grid-nn |") < table.index("| lang-grid-nn+mbr |")
    with pytest.raises(ValueError, match="unknown baseline"):
        make_baseline("oracle+mbr")
