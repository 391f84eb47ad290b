"""Inference speed: embedding + search per query over a pool of 962 trajectories (the paper's first test fold),
at batch 1 and batch 256, against the paper's 0.0135 ms (GTX Titan X) and the Sung-2015-style network that scores
every pool trajectory for every query (``dme.model.sung2015.score_all``), timed in the same run.

    python benchmarks/bench_inference.py                       # random weights of the paper's layer sizes
    python benchmarks/bench_inference.py --checkpoint runs/default-checkpoint --threads 1

As in the paper, input preparation (grids, bag of words) is excluded: the inputs are ready in memory. Every
timing is the mean over the stated number of queries after a warm-up.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import faiss
import numpy as np
import torch

from dme.model.config import ModelConfig
from dme.model.network import DMENetwork
from dme.model.sung2015 import Sung2015Network, score_all

PAPER_DME_MS = 0.0135
PAPER_SUNG_MS = 2.3206


def per_query_us(fn: Callable[[int], None], n_queries: int, batch: int) -> tuple[float, float]:
    """(wall, process CPU) µs per query. With one thread, CPU time is the less load-sensitive figure on a
    shared machine (it excludes time the process waited for a core)."""
    fn(0)  # warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    done = 0
    i = 0
    while done < n_queries:
        fn(i)
        done += batch
        i += 1
    return (time.perf_counter() - t0) / done * 1e6, (time.process_time() - c0) / done * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default=None, help="a DME checkpoint (default: random weights, paper sizes)")
    ap.add_argument("--pool", type=int, default=962)
    ap.add_argument("--queries", type=int, default=10_000, help="queries timed at batch 1 (paper: 10,000 runs)")
    ap.add_argument("--threads", type=int, default=1, help="torch and FAISS threads")
    ap.add_argument("--sung-queries", type=int, default=200)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    faiss.omp_set_num_threads(args.threads)
    rng = np.random.default_rng(0)

    if args.checkpoint:
        from dme.model.checkpoint import load_checkpoint

        net = load_checkpoint(args.checkpoint).network
        cfg = net.config
        source = f"checkpoint {args.checkpoint}"
    else:
        cfg = ModelConfig()
        net = DMENetwork(cfg)
        source = "random weights"
    net.eval()
    n_params = sum(p.numel() for p in net.parameters())
    pool = rng.standard_normal((args.pool, cfg.traj_dim), dtype=np.float32)
    with torch.no_grad():
        pool_z = net.embed_traj(torch.as_tensor(pool)).numpy()
    index = faiss.IndexIDMap(faiss.IndexFlatIP(pool_z.shape[1]))
    index.add_with_ids(pool_z, np.arange(args.pool, dtype=np.int64))
    n = max(args.queries, 256)
    pc = rng.random((n, cfg.pc_dim), dtype=np.float32)
    bow = (rng.random((n, cfg.lang_dim)) < 0.02).astype(np.float32)
    pc_t, bow_t = torch.as_tensor(pc), torch.as_tensor(bow)

    def dme_batch(b: int, search: str) -> Callable[[int], None]:
        def run(i: int) -> None:
            a = (i * b) % (n - b + 1)
            with torch.no_grad():
                z = net.embed_pl(pc_t[a : a + b], bow_t[a : a + b]).numpy()
            if search == "faiss":
                index.search(z, 1)
            elif search == "numpy":
                np.argmax(z @ pool_z.T, axis=1)

        return run

    rows = []
    for b in (1, 256):
        q = args.queries if b == 1 else max(args.queries, 256 * 40)
        embed = per_query_us(dme_batch(b, "none"), q, b)
        total = per_query_us(dme_batch(b, "faiss"), q, b)
        numpy_total = per_query_us(dme_batch(b, "numpy"), q, b)
        rows.append((f"DME embed + FAISS IndexFlatIP top-1, batch {b}", *total, f"embed alone {embed[1]:.1f} µs CPU"))
        rows.append((f"DME embed + numpy argmax, batch {b}", *numpy_total, ""))

    sung = Sung2015Network(cfg)
    sung.eval()
    sung_params = sum(p.numel() for p in sung.parameters())
    for b in (1, 256):
        pcs, bows = pc[:b], bow[:b]
        reps = max(1, args.sung_queries // b)
        score_all(sung, pcs, bows, pool)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(reps):
            np.argmax(score_all(sung, pcs, bows, pool), axis=1)
        us = (time.perf_counter() - t0) / (reps * b) * 1e6
        cpu = (time.process_time() - c0) / (reps * b) * 1e6
        rows.append((f"Sung-2015-style score_all + argmax, batch {b}", us, cpu, ""))

    print(f"# inference speed, pool {args.pool}, {args.threads} thread(s), {source}, torch {torch.__version__}, "
          f"faiss {faiss.__version__}, {platform.processor() or platform.machine()}")  # fmt: skip
    print(f"# DME parameters {n_params:,}; Sung-2015-style parameters {sung_params:,}")
    print(f"# load average {os.getloadavg()[0]:.1f} at the end")
    print(f"{'method':<50} {'wall µs/q':>10} {'CPU µs/q':>9}  {'CPU vs 13.5 µs':>14}  note")
    for name, us, cpu, note in rows:
        print(f"{name:<50} {us:>10.2f} {cpu:>9.2f}  {cpu / (PAPER_DME_MS * 1000):>13.2f}×  {note}")
    print(f"paper: DME {PAPER_DME_MS * 1000:.1f} µs, Sung et al. {PAPER_SUNG_MS * 1000:.0f} µs (GTX Titan X, Theano)")


if __name__ == "__main__":
    main()
