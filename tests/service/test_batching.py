"""Micro-batching returns exactly what unbatched embedding + search returns, and really batches.

pytest tests/service/test_batching.py
"""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from dme_client import AsyncDMEClient

from dme.language import tokenize
from index_builder.artifact import load_artifact
from index_builder.inputs import part_inputs
from index_builder.testing import INSTRUCTIONS, load_linear_model
from service.batching import MicroBatcher, embed_and_search


def test_batched_equals_unbatched_in_process(artifacts: dict[str, Path]) -> None:
    art = load_artifact(artifacts["a"], load_linear_model)
    rng = np.random.default_rng(0)
    inputs = [
        part_inputs(art.model, rng.normal(scale=0.03, size=(100, 3)), tokenize(INSTRUCTIONS[i % 4])) for i in range(50)
    ]
    ks = [1 + i % 5 for i in range(50)]
    sizes: list[int] = []

    async def run() -> list[tuple[np.ndarray, np.ndarray]]:
        b = MicroBatcher(ThreadPoolExecutor(1), max_batch=16, max_delay_s=0.05, on_batch=sizes.append)
        await b.start()
        try:
            return await asyncio.gather(*(b.submit(art, pc, bow, k) for (pc, bow), k in zip(inputs, ks, strict=True)))
        finally:
            await b.stop()

    results = asyncio.run(run())
    assert max(sizes) == 16 and sum(sizes) == 50  # batches were formed, capped at max_batch
    for (pc, bow), k, (scores, ids) in zip(inputs, ks, results, strict=True):
        _, s1, i1 = embed_and_search(art, pc[None], bow[None], k)
        np.testing.assert_array_equal(ids, i1[0])
        np.testing.assert_allclose(scores, s1[0], rtol=1e-5, atol=1e-6)


def test_batcher_respects_max_delay(artifacts: dict[str, Path]) -> None:
    art = load_artifact(artifacts["a"], load_linear_model)
    pc, bow = part_inputs(art.model, np.random.default_rng(1).normal(scale=0.03, size=(50, 3)), ["pull"])

    async def run() -> float:
        b = MicroBatcher(ThreadPoolExecutor(1), max_batch=64, max_delay_s=0.02)
        await b.start()
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await b.submit(art, pc, bow, 1)  # alone: answered after about max_delay, not stuck waiting for peers
        dt = loop.time() - t0
        await b.stop()
        return dt

    assert asyncio.run(run()) < 0.5


def test_concurrent_requests_through_the_server_match_sequential_ones(server: str) -> None:
    rng = np.random.default_rng(7)
    clouds = [rng.normal(scale=0.03, size=(150, 3)).astype(np.float32) for _ in range(40)]

    async def run() -> tuple[list, list]:
        # retries: on a loaded box the shared server's shedding (DME_MAX_WAIT_MS) may refuse some of the 40 at once
        # with 429 + Retry-After; admission has its own tests, this one checks that batching changes no answer
        async with AsyncDMEClient(server, retries=5) as c:
            seq = [await c.infer_part(p, INSTRUCTIONS[i % 4], k=3) for i, p in enumerate(clouds)]
            conc = await asyncio.gather(*(c.infer_part(p, INSTRUCTIONS[i % 4], k=3) for i, p in enumerate(clouds)))
            return seq, list(conc)

    seq, conc = asyncio.run(run())
    for a, b in zip(seq, conc, strict=True):
        assert [t.id for t in a.trajectories] == [t.id for t in b.trajectories]
        np.testing.assert_allclose([t.score for t in a.trajectories], [t.score for t in b.trajectories], rtol=1e-5)
    import httpx

    text = httpx.get(server + "/metrics").text
    # some batch held more than one query: the histogram's ≤1 bucket count is below the total count
    le1 = next(float(x.split()[-1]) for x in text.splitlines() if x.startswith('dme_batch_size_bucket{le="1.0"}'))
    total = next(float(x.split()[-1]) for x in text.splitlines() if x.startswith("dme_batch_size_count"))
    assert le1 < total


def test_lone_request_skips_the_window_when_nothing_else_is_in_flight(artifacts: dict[str, Path]) -> None:
    art = load_artifact(artifacts["a"], load_linear_model)
    pc, bow = part_inputs(art.model, np.random.default_rng(2).normal(scale=0.03, size=(50, 3)), ["pull"])

    async def run(in_flight: int) -> float:
        b = MicroBatcher(ThreadPoolExecutor(1), max_batch=64, max_delay_s=1.0, in_flight=lambda: in_flight)
        await b.start()
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await b.submit(art, pc, bow, 1)
        dt = loop.time() - t0
        await b.stop()
        return dt

    assert asyncio.run(run(1)) < 0.5  # the only request in flight is in the batch: no wait
    assert asyncio.run(run(2)) >= 0.9  # another request is on its way: the window is waited out
