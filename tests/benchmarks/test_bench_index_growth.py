"""benchmarks/bench_index_growth.py helpers: the synthetic library and queries (no index built).

pytest tests/benchmarks/test_bench_index_growth.py
"""

from __future__ import annotations

import numpy as np

from tests.benchmarks.conftest import load_benchmark

growth = load_benchmark("bench_index_growth")


def test_synthetic_library_stays_around_the_base_embeddings() -> None:
    rng = np.random.default_rng(0)
    base = rng.normal(size=(50, 25)).astype(np.float32) * rng.uniform(0.5, 5.0, size=(50, 1)).astype(np.float32)
    x = growth.synthetic_library(base, 20_000, 0.1, np.random.default_rng(1))
    assert x.shape == (20_000, 25) and x.dtype == np.float32
    # every vector is within noise of a base vector or of a segment between two: nothing far outside their hull
    assert np.linalg.norm(x, axis=1).max() <= np.linalg.norm(base, axis=1).max() + 6 * 0.1 * base.std(0).max() * 5
    # half are copies plus noise: their nearest base vector is close
    d = np.linalg.norm(x[:2000, None, :] - base[None], axis=2).min(1)
    assert np.mean(d < 3 * 0.1 * np.linalg.norm(base.std(0))) > 0.45
    again = growth.synthetic_library(base, 20_000, 0.1, np.random.default_rng(1))
    np.testing.assert_array_equal(x, again)


def test_queries_start_with_the_real_ones() -> None:
    real = np.random.default_rng(2).normal(size=(30, 25)).astype(np.float32)
    q = growth.jittered_queries(real, 100, 0.1, np.random.default_rng(3))
    assert q.shape == (100, 25)
    np.testing.assert_array_equal(q[:30], real)
    assert not np.allclose(q[30:], real[:1])
    np.testing.assert_array_equal(growth.jittered_queries(real, 10, 0.1, np.random.default_rng(3)), real[:10])
