"""FAISS inner-product indexes over trajectory embeddings (sim(a, b) = a·b, docs/method.md §3).

* ``flat`` (default) — ``IndexIDMap(IndexFlatIP)``: exact, no training, stable ids.
* ``ivf`` — ``IndexIVFFlat`` with ``nlist`` lists, searched with ``nprobe``; needs training.
* ``hnsw`` — ``IndexHNSWFlat`` (graph degree ``hnsw_m``, ``efConstruction``) searched with ``efSearch``; cannot
  delete. ``hnsw_metric="l2"`` (default) builds the graph on the MIPS→L2 reduction below, ``"ip"`` builds it under
  ``METRIC_INNER_PRODUCT`` on the raw embeddings.

Both approximate kinds search (by default) the standard MIPS→L2 reduction: the embeddings are not normalised, and
coarse-quantiser or graph search under the inner product itself has poor recall (docs/benchmarks.md, "Library
growth"). Library vectors get an extra coordinate √(max‖x‖² − ‖x‖²), queries a 0 (``RemapDimensionsTransform`` in an
``IndexPreTransform``), and the L2 nearest neighbour is then the maximum inner product. Their distances are L2, so
:func:`exact_scores` re-scores the returned ids (the service does).

Approximate indexes are only offered with their recall@1 against the exact index (:func:`recall_at_1`), computed
when they are built. Search parameters are fixed on the index when it is built: the service never mutates an index
it serves (concurrent searches with different settings would race); a new setting means a new artifact.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import faiss
import numpy as np

IndexKind = Literal["flat", "ivf", "hnsw"]
HnswMetric = Literal["l2", "ip"]


@dataclass(frozen=True)
class IndexConfig:
    kind: IndexKind = "flat"
    nlist: int = 0  # IVF lists; 0 → 4·√n (at least 1, at most n)
    nprobe: int = 16  # IVF lists visited per query
    hnsw_m: int = 32  # HNSW graph degree
    ef_construction: int = 80
    ef_search: int = 64
    hnsw_metric: HnswMetric = "l2"  # l2: graph on the MIPS→L2 reduction; ip: METRIC_INNER_PRODUCT, raw vectors

    def to_json(self) -> dict[str, object]:
        return asdict(self)


def mips_to_l2(x: np.ndarray) -> np.ndarray:
    """Append √(max‖x‖² − ‖x‖²): the L2 nearest neighbour of (q, 0) is then the maximum inner product with q."""
    norms2 = np.einsum("ij,ij->i", x, x)
    extra = np.sqrt(np.maximum(norms2.max() - norms2, 0.0))[:, None] if len(x) else np.zeros((0, 1))
    return np.ascontiguousarray(np.hstack([x, extra]), np.float32)


def build_index(embeddings: np.ndarray, ids: np.ndarray, config: IndexConfig = IndexConfig()) -> faiss.Index:
    """An index over ``embeddings`` (n, d) float32 whose search returns ``ids`` (n,) int64."""
    x = np.ascontiguousarray(embeddings, np.float32)
    ids = np.ascontiguousarray(ids, np.int64)
    n, d = x.shape
    if config.kind == "flat":
        index: faiss.Index = faiss.IndexIDMap(faiss.IndexFlatIP(d))
        index.add_with_ids(x, ids)
    elif config.kind == "hnsw" and config.hnsw_metric == "ip":
        hnsw_ip = faiss.IndexHNSWFlat(d, config.hnsw_m, faiss.METRIC_INNER_PRODUCT)
        hnsw_ip.hnsw.efConstruction = config.ef_construction
        hnsw_ip.hnsw.efSearch = config.ef_search
        index = faiss.IndexIDMap(hnsw_ip)
        index.add_with_ids(x, ids)
    elif config.kind in ("ivf", "hnsw"):
        if config.kind == "hnsw" and config.hnsw_metric != "l2":
            raise ValueError(f"unknown HNSW metric {config.hnsw_metric!r}; choose l2 or ip")
        augmented = mips_to_l2(x)
        if config.kind == "ivf":
            nlist = config.nlist or max(1, min(n, int(4 * np.sqrt(n))))
            quantizer = faiss.IndexFlatL2(d + 1)
            inner: faiss.Index = faiss.IndexIVFFlat(quantizer, d + 1, nlist, faiss.METRIC_L2)
            inner.train(augmented)
            inner.nprobe = min(config.nprobe, nlist)
            inner.own_fields = True
            quantizer.this.disown()
        else:
            hnsw = faiss.IndexHNSWFlat(d + 1, config.hnsw_m)  # L2 on the MIPS-reduced vectors
            hnsw.hnsw.efConstruction = config.ef_construction
            hnsw.hnsw.efSearch = config.ef_search
            inner = faiss.IndexIDMap(hnsw)
        inner.add_with_ids(augmented, ids)
        index = faiss.IndexPreTransform(faiss.RemapDimensionsTransform(d, d + 1, False), inner)
        index.ntotal = inner.ntotal
    else:
        raise ValueError(f"unknown index kind {config.kind!r}; choose flat, ivf or hnsw")
    return index


def _innermost(index: faiss.Index) -> faiss.Index:
    index = faiss.downcast_index(index)
    while hasattr(index, "index") and not isinstance(index, faiss.IndexIVF):
        index = faiss.downcast_index(index.index)
    return index


def set_search_params(index: faiss.Index, config: IndexConfig) -> None:
    """Re-apply the stored search parameters after ``faiss.read_index`` (HNSW's efSearch is not serialised)."""
    inner = _innermost(index)
    if isinstance(inner, faiss.IndexHNSW):
        inner.hnsw.efSearch = config.ef_search
    ivf = faiss.try_extract_index_ivf(index)
    if ivf is not None:
        ivf.nprobe = min(config.nprobe, ivf.nlist)


def exact_scores(
    embeddings: np.ndarray, row_of_id: np.ndarray, queries: np.ndarray, ids: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Inner-product scores of the returned ``ids`` (−1 = none), re-sorted best first (ties keep index order)."""
    valid = ids >= 0
    rows = row_of_id[np.where(valid, ids, 0)]
    scores = np.einsum("bkd,bd->bk", embeddings[rows], queries).astype(np.float32)
    scores[~valid] = -np.inf
    order = np.argsort(-scores, axis=1, kind="stable")
    return np.take_along_axis(scores, order, 1), np.take_along_axis(ids, order, 1)


def recall_at_1(index: faiss.Index, exact: faiss.Index, queries: np.ndarray) -> float:
    """Fraction of queries whose top-1 id from ``index`` equals the exact index's top-1 id."""
    q = np.ascontiguousarray(queries, np.float32)
    if len(q) == 0:
        return 1.0
    _, a = index.search(q, 1)
    _, b = exact.search(q, 1)
    return float(np.mean(a[:, 0] == b[:, 0]))
