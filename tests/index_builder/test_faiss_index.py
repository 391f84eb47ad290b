"""FAISS index kinds: HNSW recall against the exact index on a few thousand vectors, and write/read round trips
that keep each kind's search parameters.

pytest tests/index_builder/test_faiss_index.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import faiss
import numpy as np
import pytest

from index_builder.artifact import load_artifact
from index_builder.builder import BuildConfig, build_artifact
from index_builder.faiss_index import IndexConfig, _innermost, build_index, recall_at_1, set_search_params
from index_builder.testing import LinearModel, load_linear_model, tiny_dataset


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    faiss.omp_set_num_threads(1)  # HNSW construction is deterministic on one thread


def clustered(n: int, d: int = 25, seed: int = 0) -> np.ndarray:
    """Unnormalised vectors in 40 clusters of different norms (like trajectory embeddings: norms vary ~8×)."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(40, d)) * rng.uniform(0.5, 4.0, size=(40, 1))
    return (centres[rng.integers(40, size=n)] + rng.normal(scale=0.3, size=(n, d))).astype(np.float32)


@pytest.mark.parametrize("metric", ["l2", "ip"])
def test_hnsw_recall_against_exact_on_thousands_of_vectors(metric: str) -> None:
    x = clustered(4000)
    q = np.random.default_rng(1).normal(size=(400, 25)).astype(np.float32)
    ids = np.arange(10_000, 14_000, dtype=np.int64)  # ids are not row numbers
    exact = build_index(x, ids)
    cfg = IndexConfig("hnsw", hnsw_m=32, ef_construction=200, ef_search=256, hnsw_metric=metric)  # type: ignore[arg-type]
    hnsw = build_index(x, ids, cfg)
    assert hnsw.ntotal == 4000
    assert recall_at_1(hnsw, exact, q) >= 0.95  # measured: l2 and ip both above 0.96
    _, got = hnsw.search(q, 5)
    assert np.isin(got, ids).all()
    # a tiny efSearch explores less of the graph: never better than the wide search
    set_search_params(hnsw, dataclasses.replace(cfg, ef_search=1))
    assert _innermost(hnsw).hnsw.efSearch == 1
    assert recall_at_1(hnsw, exact, q) <= recall_at_1(build_index(x, ids, cfg), exact, q)


@pytest.mark.parametrize(
    "cfg",
    [
        IndexConfig("flat"),
        IndexConfig("ivf", nlist=32, nprobe=5),
        IndexConfig("hnsw", hnsw_m=16, ef_construction=40, ef_search=37),
        IndexConfig("hnsw", hnsw_m=16, ef_construction=40, ef_search=37, hnsw_metric="ip"),
    ],
    ids=["flat", "ivf", "hnsw-l2", "hnsw-ip"],
)
def test_write_read_round_trip_keeps_results_and_search_parameters(cfg: IndexConfig, tmp_path: Path) -> None:
    x = clustered(3000, seed=2)
    ids = np.arange(3000, dtype=np.int64) * 3 + 7
    q = np.random.default_rng(3).normal(size=(200, 25)).astype(np.float32)
    index = build_index(x, ids, cfg)
    before = index.search(q, 4)
    path = tmp_path / "index.faiss"
    faiss.write_index(index, str(path))
    back = faiss.read_index(str(path))
    set_search_params(back, cfg)
    inner = _innermost(back)
    if cfg.kind == "hnsw":
        assert inner.hnsw.efSearch == cfg.ef_search
        want = faiss.METRIC_INNER_PRODUCT if cfg.hnsw_metric == "ip" else faiss.METRIC_L2
        assert inner.metric_type == want
    if cfg.kind == "ivf":
        assert faiss.extract_index_ivf(back).nprobe == cfg.nprobe
    after = back.search(q, 4)
    np.testing.assert_array_equal(after[1], before[1])
    np.testing.assert_allclose(after[0], before[0], rtol=1e-6)


def test_unknown_hnsw_metric_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown HNSW metric 'cosine'"):
        build_index(clustered(50), np.arange(50), IndexConfig("hnsw", hnsw_metric="cosine"))  # type: ignore[arg-type]


def test_artifact_records_the_hnsw_settings_and_loads_them_back(tmp_path: Path) -> None:
    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    cfg = IndexConfig("hnsw", hnsw_m=12, ef_construction=50, ef_search=29, hnsw_metric="ip")
    m = build_artifact(BuildConfig(str(ckpt), index=cfg, segments=False), tmp_path / "art", load_linear_model,
                       dataset=tiny_dataset(n_pairs=20))  # fmt: skip
    assert m["config"]["index"] == cfg.to_json()
    assert m["index"]["kind"] == "hnsw"
    art = load_artifact(tmp_path / "art", load_linear_model)
    inner = _innermost(art.index)
    assert isinstance(inner, faiss.IndexHNSWFlat)
    assert inner.hnsw.efSearch == 29 and inner.metric_type == faiss.METRIC_INNER_PRODUCT
    q = art.library.embeddings[:3] * 1.1
    scores, got = art.search(q, 3)
    brute = np.argsort(-(q @ art.library.embeddings.T), axis=1)[:, :3]
    np.testing.assert_array_equal(got, art.library.ids[brute])
    np.testing.assert_allclose(scores, np.einsum("bkd,bd->bk", art.library.embeddings[brute], q), rtol=1e-5)
