"""Library growth: FAISS search time and recall@1 (against the exact index) for 10³, 10⁵ and 10⁶ trajectories,
exact ``IndexFlatIP`` vs IVF and HNSW (the builder's ``--index`` options, same code path).

    python benchmarks/bench_index_growth.py                              # sizes 1e3 1e5 1e6, 1 thread
    python benchmarks/bench_index_growth.py --sizes 1000 100000 --threads 2 --checkpoint runs/default-checkpoint

Library embeddings: random trajectory-like 150-d inputs through the trajectory branch (a checkpoint's, or the
paper-sized network with random weights); queries: random pair inputs through the point-cloud/language branch —
the shapes the service searches. Times are per query, at batch 1 (a loop) and batch 256.
"""

from __future__ import annotations

import argparse
import time

import faiss
import numpy as np
import torch

from index_builder.faiss_index import IndexConfig, build_index, recall_at_1


def embeddings(n: int, n_queries: int, checkpoint: str | None, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    from dme.model.config import ModelConfig
    from dme.model.network import DMENetwork

    if checkpoint:
        from dme.model.checkpoint import load_checkpoint

        net = load_checkpoint(checkpoint).network
    else:
        torch.manual_seed(seed)
        net = DMENetwork(ModelConfig())
    net.eval()
    cfg = net.config
    rng = np.random.default_rng(seed)
    out = []
    with torch.no_grad():
        for a in range(0, n, 100_000):
            b = min(n, a + 100_000)
            x = rng.standard_normal((b - a, cfg.traj_dim), dtype=np.float32)
            out.append(net.embed_traj(torch.as_tensor(x)).numpy())
        pc = rng.random((n_queries, cfg.pc_dim), dtype=np.float32)
        bow = (rng.random((n_queries, cfg.lang_dim)) < 0.02).astype(np.float32)
        q = net.embed_pl(torch.as_tensor(pc), torch.as_tensor(bow)).numpy()
    return np.concatenate(out), q


def time_search(index: faiss.Index, q: np.ndarray, batch: int, min_queries: int = 200) -> float:
    index.search(q[:batch], 1)
    t0 = time.perf_counter()
    done = 0
    while done < min_queries:
        for a in range(0, len(q) - batch + 1, batch):
            index.search(q[a : a + batch], 1)
            done += batch
            if done >= min_queries and batch == 1:
                break
    return (time.perf_counter() - t0) / done * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000, 100_000, 1_000_000])
    ap.add_argument("--queries", type=int, default=1024)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--nprobe", type=int, default=16)
    ap.add_argument("--hnsw-m", type=int, default=32)
    ap.add_argument("--ef-search", type=int, default=64)
    ap.add_argument("--hnsw-max-n", type=int, default=200_000, help="skip HNSW above this size (slow build)")
    args = ap.parse_args()
    faiss.omp_set_num_threads(args.threads)
    torch.set_num_threads(args.threads)
    print(f"# index growth: {args.threads} thread(s), {args.queries} queries, faiss {faiss.__version__}")
    print(f"{'n':>9} {'index':<28} {'build s':>8} {'µs/q b=1':>10} {'µs/q b=256':>11} {'recall@1':>9}")
    for n in args.sizes:
        x, q = embeddings(n, args.queries, args.checkpoint)
        ids = np.arange(n, dtype=np.int64)
        configs = [
            ("flat (exact)", IndexConfig("flat")),
            (f"ivf nlist=4√n nprobe={args.nprobe}", IndexConfig("ivf", nprobe=args.nprobe)),
            (
                f"hnsw M={args.hnsw_m} ef={args.ef_search}",
                IndexConfig("hnsw", hnsw_m=args.hnsw_m, ef_search=args.ef_search),
            ),
        ]
        exact = None
        for name, cfg in configs:
            if cfg.kind == "hnsw" and n > args.hnsw_max_n:
                print(f"{n:>9,} {name:<28} skipped (n > --hnsw-max-n {args.hnsw_max_n:,})", flush=True)
                continue
            t0 = time.perf_counter()
            index = build_index(x, ids, cfg)
            build_s = time.perf_counter() - t0
            if exact is None:
                exact = index
            b1 = time_search(index, q, 1)
            b256 = time_search(index, q, 256, min_queries=1024)
            rec = recall_at_1(index, exact, q)
            print(f"{n:>9,} {name:<28} {build_s:>8.2f} {b1:>10.1f} {b256:>11.2f} {rec:>9.4f}", flush=True)


if __name__ == "__main__":
    main()
