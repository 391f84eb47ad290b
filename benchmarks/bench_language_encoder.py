"""Cost of the sentence encoder (dme.language_encoder) per instruction: ``python benchmarks/bench_language_encoder.py``.

Times ``embed_texts`` with its memo off (every text encoded) at batch 1 (one instruction per call, what a service
request costs) and batched (``--batch`` instructions per call, what training and the index builder do), on each of
``--threads`` torch thread counts. Instructions are distinct robot-manual sentences of 3–9 words. Prints the model
load time (once per process) and, per case, the median over ``--repeats`` calls (after a warm-up) of the ms per
instruction, as a markdown table and a JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import torch

VERBS = ("open", "close", "pull out", "push in", "turn", "rotate", "press", "lift", "slide", "twist")
OBJECTS = ("the drawer", "the faucet", "the microwave door", "the left knob", "the top handle", "the dial", "the tap")
TAILS = ("", "slowly", "all the way", "clockwise", "to the right", "until it clicks", "half way then release")


def instructions(n: int) -> list[str]:
    """``n`` distinct instructions (a numbered suffix once the combinations run out)."""
    out = []
    k = 0
    while len(out) < n:
        v, o, t = VERBS[k % len(VERBS)], OBJECTS[(k // len(VERBS)) % len(OBJECTS)], TAILS[k % len(TAILS)]
        rounds = k // (len(VERBS) * len(OBJECTS))
        out.append(" ".join(w for w in (v, o, t, f"step {rounds}" if rounds else "") if w))
        k += 1
    return out


def ms_per_instruction(texts: list[str], batch: int, repeats: int) -> float:
    from dme.language_encoder import embed_texts

    embed_texts(texts[:batch], batch_size=batch, cache=False)  # warm-up
    per = []
    for r in range(repeats):
        chunk = texts[(r * batch) % len(texts) :][:batch]
        chunk = chunk if len(chunk) == batch else texts[:batch]
        t0 = time.perf_counter()
        embed_texts(chunk, batch_size=batch, cache=False)
        per.append((time.perf_counter() - t0) * 1000.0 / batch)
    return float(np.median(per))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=32, help="instructions per call in the batched case (default 32)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts (default 1 2)")
    ap.add_argument("--repeats", type=int, default=30, help="timed calls per case (default 30)")
    args = ap.parse_args(argv)
    if args.batch < 1 or args.repeats < 1 or min(args.threads) < 1:
        ap.error("--batch, --repeats and --threads must be ≥ 1")

    from dme.language_encoder import ENCODER_ID, get_encoder

    t0 = time.perf_counter()
    get_encoder()
    load_s = time.perf_counter() - t0
    texts = instructions(max(args.batch * args.repeats, 64))
    rows = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        for batch in (1, args.batch):
            rows.append({"threads": threads, "batch": batch, "ms": ms_per_instruction(texts, batch, args.repeats)})
    print(f"{ENCODER_ID}: load {load_s:.1f} s; {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print("| threads | batch | ms / instruction |\n|---|---|---|")
    for r in rows:
        print(f"| {r['threads']} | {r['batch']} | {r['ms']:.2f} |")
    print(json.dumps({"encoder": ENCODER_ID, "load_s": round(load_s, 2), "cases": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
