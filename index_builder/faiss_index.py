"""FAISS inner-product indexes over trajectory embeddings (sim(a, b) = a·b, method.md §3).

* ``flat`` (default) — ``IndexIDMap(IndexFlatIP)``: exact, no training, stable ids.
* ``ivf`` — ``IndexIVFFlat`` (inner product) with ``nlist`` lists, searched with ``nprobe``; needs training.
* ``hnsw`` — ``IndexIDMap(IndexHNSWFlat(M, inner product))`` with ``efSearch``; cannot delete.

Approximate indexes are only offered with their recall@1 against the exact index measured
(:func:`recall_at_1`). Search parameters are fixed on the index when it is built: the service never mutates
an index it serves (concurrent searches with different settings would race); a new setting means a new artifact.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import faiss
import numpy as np

IndexKind = Literal["flat", "ivf", "hnsw"]


@dataclass(frozen=True)
class IndexConfig:
    kind: IndexKind = "flat"
    nlist: int = 0  # IVF lists; 0 → 4·√n (at least 1, at most n)
    nprobe: int = 16  # IVF lists visited per query
    hnsw_m: int = 32  # HNSW graph degree
    ef_construction: int = 80
    ef_search: int = 64

    def to_json(self) -> dict[str, object]:
        return asdict(self)


def build_index(embeddings: np.ndarray, ids: np.ndarray, config: IndexConfig = IndexConfig()) -> faiss.Index:
    """An index over ``embeddings`` (n, d) float32 whose search returns ``ids`` (n,) int64."""
    x = np.ascontiguousarray(embeddings, np.float32)
    ids = np.ascontiguousarray(ids, np.int64)
    n, d = x.shape
    if config.kind == "flat":
        index: faiss.Index = faiss.IndexIDMap(faiss.IndexFlatIP(d))
        index.add_with_ids(x, ids)
    elif config.kind == "ivf":
        nlist = config.nlist or max(1, min(n, int(4 * np.sqrt(n))))
        quantizer = faiss.IndexFlatIP(d)
        ivf = faiss.IndexIVFFlat(quantizer, d, nlist, faiss.METRIC_INNER_PRODUCT)
        ivf.train(x)
        ivf.add_with_ids(x, ids)
        ivf.nprobe = min(config.nprobe, nlist)
        ivf.own_fields = True
        quantizer.this.disown()
        index = ivf
    elif config.kind == "hnsw":
        hnsw = faiss.IndexHNSWFlat(d, config.hnsw_m, faiss.METRIC_INNER_PRODUCT)
        hnsw.hnsw.efConstruction = config.ef_construction
        hnsw.hnsw.efSearch = config.ef_search
        index = faiss.IndexIDMap(hnsw)
        index.add_with_ids(x, ids)
    else:
        raise ValueError(f"unknown index kind {config.kind!r}; choose flat, ivf or hnsw")
    return index


def set_search_params(index: faiss.Index, config: IndexConfig) -> None:
    """Re-apply the stored search parameters after ``faiss.read_index`` (HNSW's efSearch is not serialised)."""
    inner = faiss.downcast_index(index.index) if isinstance(index, faiss.IndexIDMap) else index
    if isinstance(inner, faiss.IndexHNSWFlat):
        inner.hnsw.efSearch = config.ef_search
    ivf = faiss.try_extract_index_ivf(index)
    if ivf is not None:
        ivf.nprobe = min(config.nprobe, ivf.nlist)


def recall_at_1(index: faiss.Index, exact: faiss.Index, queries: np.ndarray) -> float:
    """Fraction of queries whose top-1 id from ``index`` equals the exact index's top-1 id."""
    q = np.ascontiguousarray(queries, np.float32)
    if len(q) == 0:
        return 1.0
    _, a = index.search(q, 1)
    _, b = exact.search(q, 1)
    return float(np.mean(a[:, 0] == b[:, 0]))
