"""Cost of ``decode=mbr`` per query (service.decoding): a whole-library FAISS search instead of top-k, and the
consensus ranking (one (n,) × (n, n) product), for library sizes n; and the build-time DTW-MT matrix
(extrapolated from the pairs/s of a sample).

    python benchmarks/bench_mbr.py --sizes 24 1222 5000
"""

from __future__ import annotations

import argparse
import time
from types import SimpleNamespace

import faiss
import numpy as np


def median_ms(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return float(np.median(times))


def main() -> None:
    from dme.dtw_mt import dtw_mt_matrix
    from index_builder.testing import random_trajectory
    from service.decoding import mbr_rank

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[24, 1222, 5000])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--dtw-sample", type=int, default=400, help="trajectories of the DTW-MT timing sample")
    args = ap.parse_args()
    faiss.omp_set_num_threads(1)
    rng = np.random.default_rng(0)
    for n in args.sizes:
        emb = rng.normal(size=(n, 25)).astype(np.float32)
        index = faiss.IndexIDMap(faiss.IndexFlatIP(25))
        index.add_with_ids(emb, np.arange(n, dtype=np.int64))
        q = rng.normal(size=(1, 25)).astype(np.float32)
        d = rng.uniform(0, 50, (n, n)).astype(np.float32)
        art = SimpleNamespace(dtw=(d + d.T) / 2, library=[None] * n, _row_of_id=np.arange(n))  # float32, as built
        top = median_ms(lambda index=index, q=q: index.search(q, 10), args.repeats)
        whole = median_ms(lambda index=index, q=q, n=n: index.search(q, n), args.repeats)
        s, i = index.search(q, n)
        rank = median_ms(lambda a=art, s=s, i=i: mbr_rank(a, s[0], i[0], 10), args.repeats)  # type: ignore[misc]
        print(
            f"n={n:>6}: search top-10 {top:.3f} ms, whole library {whole:.3f} ms, mbr ranking {rank:.3f} ms "
            f"→ added {whole - top + rank:.3f} ms/query; matrix {n * n * 4 / 2**20:.1f} MiB",
            flush=True,
        )
    trajs = [random_trajectory(rng, int(rng.integers(3, 9))) for _ in range(args.dtw_sample)]
    dtw_mt_matrix(trajs[:3], use_cache=False, progress=False)  # compile / load the kernels
    t0 = time.perf_counter()
    dtw_mt_matrix(trajs, use_cache=False, progress=False)
    rate = args.dtw_sample * (args.dtw_sample - 1) / 2 / (time.perf_counter() - t0)
    for n in args.sizes:
        pairs = n * (n - 1) // 2
        print(f"build: DTW-MT matrix n={n}: {pairs:,} pairs ≈ {pairs / rate:.1f} s wall at {rate:,.0f} pairs/s")


if __name__ == "__main__":
    main()
