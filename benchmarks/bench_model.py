"""Per-query inference time, DME vs the Sung et al. 2015-style model: ``python benchmarks/bench_model.py``.

Like the paper's measurement (docs/method.md §6): a pool of 962 trajectories, inputs prepared beforehand,
untrained networks of the paper's sizes (D_p = 2000, |V| = 231), one query at a time, single thread.
DME embeds the query (Φ_PL) and takes the argmax of the dot products with the pre-embedded pool; sung2015 scores
every (query, τ) combination with :func:`dme.model.sung2015.score_all`.
"""

from __future__ import annotations

import argparse
import time

import torch

from dme.model.config import ModelConfig
from dme.model.network import DMENetwork, parameter_count
from dme.model.sung2015 import Sung2015Network, time_score_all


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--pool", type=int, default=962)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    cfg = ModelConfig(pc_dim=2000, lang_dim=231)
    dme, sung = DMENetwork(cfg).eval(), Sung2015Network(cfg).eval()
    pool = torch.randn(args.pool, 150)
    with torch.no_grad():
        z_pool = dme.embed_traj(pool)
        pc, bow = torch.rand(1, 2000), torch.rand(1, 231)
        for _ in range(10):
            int(torch.argmax(dme.embed_pl(pc, bow) @ z_pool.T))
        t0 = time.perf_counter()
        for _ in range(args.repeats):
            int(torch.argmax(dme.embed_pl(pc, bow) @ z_pool.T))
        t_dme = (time.perf_counter() - t0) / args.repeats
    t_sung = time_score_all(sung, args.pool, repeats=max(1, args.repeats // 4))
    print(f"pool {args.pool}, threads {args.threads}")
    print(f"dme       {parameter_count(dme):>8,d} params  {1e3 * t_dme:8.3f} ms/query")
    print(f"sung2015  {parameter_count(sung):>8,d} params  {1e3 * t_sung:8.3f} ms/query  ({t_sung / t_dme:.1f}x)")


if __name__ == "__main__":
    main()
