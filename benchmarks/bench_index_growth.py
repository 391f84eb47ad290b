"""Library growth: FAISS build time, size, recall@1 (against the exact index) and per-query latency for libraries
of 10⁴–10⁶ trajectories, exact ``IndexFlatIP`` vs IVF and HNSW (the builder's ``--index`` options, same code path:
:func:`index_builder.faiss_index.build_index`).

    python benchmarks/bench_index_growth.py --sizes 10000 100000           # artifacts/default, 1 search thread
    python benchmarks/bench_index_growth.py --sizes 1000000 --nprobe 16 32 64 --hnsw 32:80 --ef-search 128 512

Library vectors: synthetic, drawn around the artifact's own library embeddings (what its checkpoint makes of
real trajectories): each is one random library embedding (half of them) or a random convex mixture ``w·a +
(1−w)·b`` of two (``w ~ U(0, 1)``), plus Gaussian noise of ``--noise`` × the per-dimension standard deviation of
the library embeddings. Queries: the embeddings of the artifact's dataset pairs (``pair_queries``: the part and
instruction inputs the service embeds), then jittered copies of them (same noise rule) up to ``--queries``.

Search is pinned to one FAISS thread (``faiss.omp_set_num_threads(1)``) and timed query by query at batch 1 (what
one request costs): wall and thread CPU time per query, median and p99. Building may use ``--build-threads``.
Each search setting in a sweep (``--nprobe``, ``--ef-search``) is applied to one built index, as
``set_search_params`` does on load. Size = the serialised index (``faiss.serialize_index``), what ``index.faiss``
takes on disk and, within a few per cent, in memory.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Iterator
from pathlib import Path

import faiss
import numpy as np

from index_builder.faiss_index import HnswMetric, IndexConfig, build_index, set_search_params


def library_and_queries(artifact: Path) -> tuple[np.ndarray, np.ndarray]:
    """(library embeddings (n, d), real pair-query embeddings (m, d)) of an artifact and its dataset."""
    from index_builder.artifact import load_artifact
    from index_builder.builder import load_dataset, pair_queries

    art = load_artifact(artifact)
    cfg = art.manifest["config"]
    ds = load_dataset(cfg["dataset"], cfg.get("data_path"), **cfg.get("dataset_options", {}))
    q = pair_queries(art.model, ds)
    if len(q) == 0:
        raise SystemExit(f"{artifact}: its dataset has no (part, instruction) pairs to use as queries")
    return np.asarray(art.library.embeddings, np.float32), q


def synthetic_library(base: np.ndarray, n: int, noise: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` vectors around ``base`` (see the module docstring), generated in chunks."""
    scale = (base.std(axis=0) * noise).astype(np.float32)
    out = np.empty((n, base.shape[1]), np.float32)
    for lo in range(0, n, 200_000):
        m = min(n, lo + 200_000) - lo
        a = base[rng.integers(len(base), size=m)]
        b = base[rng.integers(len(base), size=m)]
        w = rng.random((m, 1), dtype=np.float32)
        mix = rng.random((m, 1)) < 0.5
        out[lo : lo + m] = np.where(mix, w * a + (1 - w) * b, a) + rng.standard_normal(a.shape, np.float32) * scale
    return out


def jittered_queries(real: np.ndarray, n: int, noise: float, rng: np.random.Generator) -> np.ndarray:
    if n <= len(real):
        return np.ascontiguousarray(real[:n], np.float32)
    extra = real[rng.integers(len(real), size=n - len(real))]
    extra = extra + rng.standard_normal(extra.shape, np.float32) * (real.std(axis=0) * noise)
    return np.ascontiguousarray(np.concatenate([real, extra]), np.float32)


def per_query_us(index: faiss.Index, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(top-1 ids, wall µs, thread-CPU µs) of each query searched alone."""
    index.search(q[:1], 1)
    ids = np.empty(len(q), np.int64)
    wall = np.empty(len(q))
    cpu = np.empty(len(q))
    for i in range(len(q)):
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        _, got = index.search(q[i : i + 1], 1)
        wall[i] = (time.perf_counter_ns() - t0) / 1e3
        cpu[i] = (time.thread_time_ns() - c0) / 1e3
        ids[i] = got[0, 0]
    return ids, wall, cpu


def settings(args: argparse.Namespace) -> Iterator[tuple[IndexConfig, list[tuple[str, IndexConfig]]]]:
    """(the build's IndexConfig, [(label, IndexConfig of a search setting)]) per index to build; exact first."""
    yield IndexConfig("flat"), [("exact", IndexConfig("flat"))]
    if args.nprobe:
        build = IndexConfig("ivf", nlist=args.nlist, nprobe=args.nprobe[0])
        yield build, [(f"nprobe={p}", dataclasses.replace(build, nprobe=p)) for p in args.nprobe]
    for spec in args.hnsw:
        metric, _, rest = spec.rpartition("/")
        m, _, efc = rest.partition(":")
        if metric not in ("", "l2", "ip"):
            raise SystemExit(f"--hnsw {spec!r}: metric must be l2 or ip")
        hnsw_metric: HnswMetric = "ip" if metric == "ip" else "l2"
        build = IndexConfig("hnsw", hnsw_m=int(m), ef_construction=int(efc or 80), hnsw_metric=hnsw_metric)
        yield build, [(f"ef={e}", dataclasses.replace(build, ef_search=e)) for e in args.ef_search]


def describe(cfg: IndexConfig, n: int) -> str:
    if cfg.kind == "ivf":
        nlist = cfg.nlist or max(1, min(n, int(4 * np.sqrt(n))))  # build_index's default
        return f"nlist={nlist}" + (" (4√n)" if not cfg.nlist else "")
    if cfg.kind == "hnsw":
        return f"{cfg.hnsw_metric} M={cfg.hnsw_m} efC={cfg.ef_construction}"
    return ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--artifact", type=Path, default=Path("artifacts/default"))
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--queries", type=int, default=1000)
    ap.add_argument("--noise", type=float, default=0.1, help="noise, × the per-dimension std of the library")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--build-threads", type=int, default=1, help="FAISS threads while building (search: 1)")
    ap.add_argument("--nlist", type=int, default=0, help="IVF lists (0: 4·√n)")
    ap.add_argument("--nprobe", type=int, nargs="*", default=[16, 32, 64], help="IVF settings (none: no IVF)")
    ap.add_argument("--hnsw", nargs="*", default=["l2/32:80", "ip/32:80"], help="HNSW graphs, [l2|ip/]M:efConstruction")
    ap.add_argument("--ef-search", type=int, nargs="+", default=[64, 256, 512])
    args = ap.parse_args()

    base, real = library_and_queries(args.artifact)
    print(
        f"# index growth: {args.artifact} ({len(base)} library embeddings, d={base.shape[1]}, {len(real)} pair "
        f"queries), noise {args.noise}, {args.queries} queries, search 1 thread, build {args.build_threads}, "
        f"faiss {faiss.__version__}"
    )
    print(
        "| n | index | build params | search | build s | size MB | recall@1 | wall µs/q median | p99 "
        "| CPU µs/q median | p99 |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in args.sizes:
        rng = np.random.default_rng(args.seed)
        x = synthetic_library(base, n, args.noise, rng)
        q = jittered_queries(real, args.queries, args.noise, rng)
        ids = np.arange(n, dtype=np.int64)
        truth = None
        for build_cfg, searches in settings(args):
            faiss.omp_set_num_threads(args.build_threads)
            t0 = time.perf_counter()
            index = build_index(x, ids, build_cfg)
            build_s = time.perf_counter() - t0
            size_mb = len(faiss.serialize_index(index)) / 2**20
            faiss.omp_set_num_threads(1)
            if truth is None:  # the exact index comes first
                _, got = index.search(q, 1)
                truth = got[:, 0]
            for label, search_cfg in searches:
                set_search_params(index, search_cfg)
                top1, wall, cpu = per_query_us(index, q)
                recall = float(np.mean(top1 == truth))
                print(
                    f"| {n:,} | {build_cfg.kind} | {describe(build_cfg, n)} | {label} | {build_s:.1f} | "
                    f"{size_mb:.1f} | "
                    f"{recall:.4f} | {np.median(wall):.0f} | {np.percentile(wall, 99):.0f} | "
                    f"{np.median(cpu):.0f} | {np.percentile(cpu, 99):.0f} |",
                    flush=True,
                )
            del index


if __name__ == "__main__":
    main()
