"""Inference speed: embedding + search per query over a pool of 962 trajectories (the paper's first test fold),
at batch 1 and batch 256, at each query-embedding precision and thread configuration, against the paper's
0.0135 ms (GTX Titan X) and the Sung-2015-style network that scores every pool trajectory for every query
(``dme.model.sung2015.score_all``, float32), timed in the same run.

    python benchmarks/bench_inference.py                       # random weights of the paper's layer sizes
    python benchmarks/bench_inference.py --checkpoint dme/weights/default --precision all --threads all
    python benchmarks/bench_inference.py --checkpoint dme/weights/default --precision fp32 --threads 1

``--precision``: fp32, bf16, int8 (``LoadedModel.set_precision``; the pool is embedded in fp32) or ``all`` (those
this CPU runs natively). ``--threads``: a comma list of configurations, each timed in its own child process (so
that OpenMP environment variables take effect):

* ``1``          1 torch + 1 FAISS thread (the service default)
* ``2``          2 torch + 2 FAISS threads
* ``2t``         2 torch threads, 1 FAISS thread
* ``2-passive``  as ``2t``, with ``OMP_WAIT_POLICY=PASSIVE`` (idle OpenMP threads sleep instead of spinning)
* ``split``      two Python worker threads × 1 intra-op thread, each embedding + searching half of every batch
* ``pipe``       two Python worker threads × 1 intra-op thread, each running whole batches (two concurrent
                 callers: the throughput of two compute workers)

``--agreement DATASET:FOLD`` (with ``--checkpoint``) instead measures what each precision costs in answers: top-1
agreement with fp32 and max |score difference| over every pair of the dataset against the fold's pool (the
checkpoint's own fold), and the DTW-MT accuracy (< 10) and mean DTW-MT of fp32 and each precision on the fold's
test pairs when FOLD is a number::

    python benchmarks/bench_inference.py --checkpoint /tmp/h2-pack-fold1 --agreement robobarista-derived:1

As in the paper, input preparation (grids, bag of words) is excluded: the inputs are ready in memory. Each figure
is the median over ``--repeats`` (≥ 5) timed repeats after a warm-up; wall µs/query is the throughput figure,
process CPU µs/query (all threads) the load-insensitive cost.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

PAPER_DME_MS = 0.0135
PAPER_SUNG_MS = 2.3206
THREAD_CONFIGS: dict[str, dict[str, Any]] = {
    "1": {"torch": 1, "faiss": 1, "workers": 1, "env": {}},
    "2": {"torch": 2, "faiss": 2, "workers": 1, "env": {}},
    "2t": {"torch": 2, "faiss": 1, "workers": 1, "env": {}},
    "2-passive": {"torch": 2, "faiss": 1, "workers": 1, "env": {"OMP_WAIT_POLICY": "PASSIVE"}},
    "split": {"torch": 1, "faiss": 1, "workers": 2, "mode": "split", "env": {}},
    "pipe": {"torch": 1, "faiss": 1, "workers": 2, "mode": "pipe", "env": {}},
}


def median_per_query_us(run: Callable[[], int], repeats: int) -> tuple[float, float]:
    """Median (wall, process CPU) µs per query over ``repeats`` calls of ``run`` (which returns its query count),
    after one warm-up call."""
    run()
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        n = run()
        walls.append((time.perf_counter() - t0) / n * 1e6)
        cpus.append((time.process_time() - c0) / n * 1e6)
    return float(np.median(walls)), float(np.median(cpus))


def child(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Time one thread configuration (this process) for every precision; returns the rows."""
    import faiss
    import torch

    from dme.model.checkpoint import LoadedModel, load_checkpoint
    from dme.model.config import ModelConfig, RunConfig
    from dme.model.network import DMENetwork
    from dme.model.sung2015 import Sung2015Network, score_all

    cfg_t = THREAD_CONFIGS[args.child]
    torch.set_num_threads(cfg_t["torch"])
    faiss.omp_set_num_threads(cfg_t["faiss"])
    rng = np.random.default_rng(0)
    if args.checkpoint:
        model = load_checkpoint(args.checkpoint)
    else:
        from dme.language import Vocabulary
        from dme.model.inputs import Normalization

        run_cfg = RunConfig()
        vocab = Vocabulary(("<unk>", *(f"w{i}" for i in range(run_cfg.model.lang_dim - 1))))
        norm = Normalization("compact", 1.0, np.zeros(150, np.float32), np.ones(150, np.float32))
        model = LoadedModel(DMENetwork(ModelConfig()).eval(), run_cfg, vocab, norm, {}, Path("."))
    cfg = model.config.model
    pool = rng.standard_normal((args.pool, cfg.traj_dim), dtype=np.float32)
    pool_z = model.embed_trajectories(pool)  # fp32 library
    index = faiss.IndexIDMap(faiss.IndexFlatIP(pool_z.shape[1]))
    index.add_with_ids(pool_z, np.arange(args.pool, dtype=np.int64))
    n = 10240
    pc = rng.random((n, cfg.pc_dim), dtype=np.float32)
    bow = (rng.random((n, cfg.lang_dim)) < 0.02).astype(np.float32)
    workers = cfg_t["workers"]
    mode = cfg_t.get("mode", "")
    ex = ThreadPoolExecutor(workers) if workers > 1 else None

    pool_t = torch.from_numpy(pool_z)

    def one(a: int, b: int, search: str) -> None:
        z = model.embed_pairs(pc[a : a + b], bow[a : a + b])
        if search == "faiss":
            index.search(z, 1)
        elif search == "torch":  # exact inner products + argmax in torch (no FAISS)
            with torch.no_grad():
                (torch.from_numpy(z) @ pool_t.T).argmax(1)

    def batches(b: int, search: str, n_queries: int) -> Callable[[], int]:
        """One repeat: ``n_queries`` queries in batches of ``b``, cut short after ``--max-seconds`` (an overloaded
        configuration would otherwise run for hours); returns the queries done."""
        starts = [(i * b) % (n - b + 1) for i in range(max(1, n_queries // b))]

        def serial(ss: list[int], deadline: float) -> int:
            done = 0
            for a in ss:
                one(a, b, search)
                done += b
                if time.perf_counter() > deadline:
                    break
            return done

        def run() -> int:
            deadline = time.perf_counter() + args.max_seconds
            if ex is None:
                return serial(starts, deadline)
            if mode == "pipe":
                futs = [ex.submit(serial, starts[w::workers], deadline) for w in range(workers)]
                return sum(f.result() for f in futs)
            h = b // workers  # split each batch across the workers
            done = 0
            for a in starts:
                futs = [ex.submit(one, a + w * h, h, search) for w in range(workers)]
                for f in futs:
                    f.result()
                done += h * workers
                if time.perf_counter() > deadline:
                    break
            return done

        return run

    rows: list[dict[str, Any]] = []
    for precision in args.precisions:
        model.set_precision(precision)
        for b in (1, 256):
            if b == 1 and mode == "split":
                continue
            q = args.queries if b == 1 else 10240
            embed = median_per_query_us(batches(b, "", q), args.repeats)
            total = median_per_query_us(batches(b, "faiss", q), args.repeats)
            rows.append(dict(threads=args.child, precision=precision, batch=b, what="dme", wall=total[0],
                             cpu=total[1], embed_wall=embed[0], embed_cpu=embed[1]))  # fmt: skip
            if b > 1:
                w, c = median_per_query_us(batches(b, "torch", q), args.repeats)
                rows.append(dict(threads=args.child, precision=precision, batch=b, what="dme-torch", wall=w, cpu=c))
    model.set_precision("fp32")
    if args.sung_queries > 0 and workers == 1:
        sung = Sung2015Network(cfg)
        sung.eval()
        for b in (1, 256):
            reps = max(1, args.sung_queries // b)
            pcs, bows = pc[:b], bow[:b]

            def run_sung(pcs: np.ndarray = pcs, bows: np.ndarray = bows, reps: int = reps) -> int:
                deadline = time.perf_counter() + args.max_seconds
                for i in range(reps):
                    np.argmax(score_all(sung, pcs, bows, pool), axis=1)
                    if time.perf_counter() > deadline:
                        return (i + 1) * len(pcs)
                return reps * len(pcs)

            w, c = median_per_query_us(run_sung, args.repeats)
            rows.append(dict(threads=args.child, precision="fp32", batch=b, what="sung", wall=w, cpu=c))
    if ex is not None:
        ex.shutdown()
    return rows


def agreement(checkpoint: str, spec: str, precisions: list[str]) -> None:
    """Print top-1 agreement with fp32, max |Δscore| and (numbered folds) test accuracy per precision."""
    import torch

    from dme.data.loading import load_dataset
    from dme.model.checkpoint import load_checkpoint
    from dme.model.data import pair_inputs_for
    from dme.model.inputs import demo_encodings
    from dme.model.method import split_for_training

    torch.set_num_threads(1)
    name, _, fold = spec.partition(":")
    model = load_checkpoint(checkpoint)
    ds = load_dataset(name)
    split = split_for_training(ds, fold or "all")
    pool = np.asarray(split.pool, np.int64)
    z_t = model.embed_trajectories(model.norm.traj(demo_encodings(ds)[pool])).astype(np.float64)
    everyone = [p.pair_id for p in ds.pairs]
    pc_t, bow_t = pair_inputs_for(split, everyone, model.vocab, model.norm, model.config.train.use_scene)
    pc, bow = pc_t.numpy(), bow_t.numpy()
    test_rows = np.asarray([everyone.index(p) for p in split.test_pairs], np.int64)
    scores: dict[str, np.ndarray] = {}
    for p in ["fp32", *[q for q in precisions if q != "fp32"]]:
        model.set_precision(p)
        scores[p] = model.embed_pairs(pc, bow).astype(np.float64) @ z_t.T
    ref = scores["fp32"]
    top_ref = ref.argmax(1)
    print(f"# {checkpoint} on {name} fold {fold or 'all'}: {len(everyone)} pairs ({len(test_rows)} test), pool "
          f"{len(pool)}; fp32 |score| ≤ {np.abs(ref).max():.1f}, median top-1 − top-2 gap "
          f"{np.median(np.diff(np.sort(ref, 1)[:, -2:], axis=1)):.3f}")  # fmt: skip
    print(f"{'precision':<9} {'top-1 agree %':>13} {'test agree %':>12} {'max |Δscore|':>12} {'rel':>8} "
          f"{'test acc %':>10} {'test DTW-MT':>11}")  # fmt: skip
    for p, s in scores.items():
        top = s.argmax(1)
        diff = np.abs(s - ref).max()
        line = f"{p:<9} {np.mean(top == top_ref) * 100:>13.2f} "
        line += f"{np.mean(top[test_rows] == top_ref[test_rows]) * 100:>12.2f} " if len(test_rows) else f"{'':>12} "
        line += f"{diff:>12.4f} {diff / np.abs(ref).max():>8.1e}"
        if len(test_rows):
            d = split.dtw[split.test_targets, pool[top[test_rows]]]
            line += f" {np.mean(d < 10.0) * 100:>10.1f} {d.mean():>11.2f}"
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default=None, help="a DME checkpoint (default: random weights, paper sizes)")
    ap.add_argument("--pool", type=int, default=962)
    ap.add_argument("--queries", type=int, default=2000, help="queries per repeat at batch 1 (batch 256: 10,240)")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats per figure; the median is reported")
    ap.add_argument("--precision", default="fp32", help="fp32 | bf16 | int8 | a comma list | all")
    ap.add_argument("--threads", default="1", help=f"comma list of {', '.join(THREAD_CONFIGS)} | all")
    ap.add_argument("--sung-queries", type=int, default=256, help="queries per repeat for Sung-2015 (0: skip)")
    ap.add_argument("--max-seconds", type=float, default=3.0, help="cut a repeat short after this many seconds")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    ap.add_argument("--agreement", default=None, metavar="DATASET:FOLD", help="answer agreement instead of speed")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--precisions", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be ≥ 1")
    if args.child:
        args.precisions = args.precisions.split(",")
        print(json.dumps(child(args)))
        return

    from dme.model.checkpoint import PRECISIONS, bf16_supported, int8_supported

    native = {"fp32": True, "bf16": bf16_supported(), "int8": int8_supported()}
    wanted = list(PRECISIONS) if args.precision == "all" else args.precision.split(",")
    for p in wanted:
        if p not in PRECISIONS:
            ap.error(f"--precision {p}: expected one of {', '.join(PRECISIONS)} or all")
    skipped = [p for p in wanted if not native[p]]
    precisions = [p for p in wanted if native[p]]
    if skipped:
        print(f"# skipped (not native on this CPU): {', '.join(skipped)}")
    if args.agreement:
        if not args.checkpoint:
            ap.error("--agreement needs --checkpoint")
        agreement(args.checkpoint, args.agreement, precisions)
        return
    configs = list(THREAD_CONFIGS) if args.threads == "all" else args.threads.split(",")
    for c in configs:
        if c not in THREAD_CONFIGS:
            ap.error(f"--threads {c}: expected one of {', '.join(THREAD_CONFIGS)} or all")
    rows: list[dict[str, Any]] = []
    load_before = os.getloadavg()
    for c in configs:
        env = {**os.environ, **THREAD_CONFIGS[c]["env"], "OMP_NUM_THREADS": str(THREAD_CONFIGS[c]["faiss"])}
        cmd = [sys.executable, __file__, "--child", c, "--precisions", ",".join(precisions)]
        for flag in ("pool", "queries", "repeats", "sung_queries", "max_seconds"):
            cmd += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
        if args.checkpoint:
            cmd += ["--checkpoint", args.checkpoint]
        print(f"# timing thread configuration {c} ...", file=sys.stderr, flush=True)
        out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
        rows += json.loads(out.strip().splitlines()[-1])
    load_after = os.getloadavg()

    import faiss
    import torch

    print(f"# inference speed, pool {args.pool}, {args.checkpoint or 'random weights'}, torch {torch.__version__}, "
          f"faiss {faiss.__version__}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"medians of {args.repeats} repeats")  # fmt: skip
    print(f"# load average (1 min) {load_before[0]:.2f} before, {load_after[0]:.2f} after; "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")  # fmt: skip
    print(f"{'threads':<10} {'method':<34} {'batch':>5} {'wall µs/q':>10} {'CPU µs/q':>9} {'embed wall':>10} "
          f"{'embed CPU':>9}  {'wall vs 13.5 µs':>15}")  # fmt: skip
    for r in rows:
        name = {"dme": f"DME {r['precision']} + FAISS top-1", "dme-torch": f"DME {r['precision']} + torch argmax",
                "sung": "Sung-2015-style score_all fp32"}[r["what"]]  # fmt: skip
        emb = f"{r['embed_wall']:>10.2f} {r['embed_cpu']:>9.2f}" if "embed_wall" in r else f"{'':>10} {'':>9}"
        print(f"{r['threads']:<10} {name:<34} {r['batch']:>5} {r['wall']:>10.2f} {r['cpu']:>9.2f} {emb}  "
              f"{r['wall'] / (PAPER_DME_MS * 1000):>14.2f}×")  # fmt: skip
    print(f"paper: DME {PAPER_DME_MS * 1000:.1f} µs, Sung et al. {PAPER_SUNG_MS * 1000:.0f} µs (GTX Titan X, Theano)")
    if args.json:
        Path(args.json).write_text(json.dumps({"load_before": load_before, "load_after": load_after, "rows": rows}))


if __name__ == "__main__":
    main()
