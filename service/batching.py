"""Micro-batching of embedding + search with a bounded wait.

Concurrent requests put ``(artifact, pc, bow, k)`` on an asyncio queue; one worker task takes the first item,
waits at most ``max_delay_s`` for more (up to ``max_batch``; not at all when every request in flight is already in
the batch), and runs one ``embed_pairs`` + one FAISS search per
artifact in the batch on a worker thread (FAISS and torch are fastest with one call per batch, not one per
thread). Each request keeps the artifact it started with, so a reload never mixes generations.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np

from index_builder.artifact import Artifact


@dataclass
class _Item:
    artifact: Artifact
    pc: np.ndarray
    bow: np.ndarray
    k: int
    future: asyncio.Future[tuple[np.ndarray, np.ndarray]] = field(repr=False)


def embed_and_search(
    artifact: Artifact, pcs: np.ndarray, bows: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(queries (B,25), scores (B,k), ids (B,k)) — the unbatched reference the batcher must reproduce."""
    q = np.ascontiguousarray(artifact.model.embed_pairs(pcs, bows), np.float32)
    scores, ids = artifact.search(q, k)
    return q, scores, ids


class MicroBatcher:
    def __init__(
        self,
        executor: Executor,
        max_batch: int = 64,
        max_delay_s: float = 0.002,
        on_batch: Callable[[int], None] | None = None,
        in_flight: Callable[[], int] | None = None,
    ) -> None:
        self.executor = executor
        self.max_batch = max_batch
        self.max_delay_s = max_delay_s
        self.on_batch = on_batch
        # requests somewhere in the pipeline (parsing, inputs, queued): when all of them are already in the batch,
        # nobody else can join it, so it is dispatched without waiting out the window
        self.in_flight = in_flight
        self._queue: asyncio.Queue[_Item] | None = None
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        self._queue = asyncio.Queue()
        self._task = asyncio.create_task(self._run(), name="dme-micro-batcher")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    async def submit(
        self, artifact: Artifact, pc: np.ndarray, bow: np.ndarray, k: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Scores (k,) and ids (k,) of one query, computed in some batch."""
        if self._queue is None:
            raise RuntimeError("micro-batcher not started")
        fut: asyncio.Future[tuple[np.ndarray, np.ndarray]] = asyncio.get_running_loop().create_future()
        await self._queue.put(_Item(artifact, pc, bow, k, fut))
        return await fut

    async def _collect(self) -> list[_Item]:
        assert self._queue is not None
        items = [await self._queue.get()]
        deadline = time.perf_counter() + self.max_delay_s
        while len(items) < self.max_batch:
            try:
                items.append(self._queue.get_nowait())
                continue
            except asyncio.QueueEmpty:
                pass
            if self.in_flight is not None and self.in_flight() <= len(items):
                break
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                break
            try:
                items.append(await asyncio.wait_for(self._queue.get(), remaining))
            except TimeoutError:
                break
        return items

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            items = await self._collect()
            if self.on_batch is not None:
                self.on_batch(len(items))
            groups: dict[int, list[_Item]] = {}
            for it in items:
                groups.setdefault(id(it.artifact), []).append(it)
            for group in groups.values():
                try:
                    kmax = max(it.k for it in group)
                    pcs = np.stack([it.pc for it in group])
                    bows = np.stack([it.bow for it in group])
                    _, scores, ids = await loop.run_in_executor(
                        self.executor, embed_and_search, group[0].artifact, pcs, bows, kmax
                    )
                except Exception as exc:  # deliver the failure to every waiting request
                    for it in group:
                        if not it.future.done():
                            it.future.set_exception(exc)
                    continue
                for row, it in enumerate(group):
                    if not it.future.done():
                        it.future.set_result((scores[row, : it.k], ids[row, : it.k]))
