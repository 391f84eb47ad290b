"""The served artifact generation and its atomic replacement.

:class:`ArtifactHolder` keeps one reference to the current :class:`~index_builder.artifact.Artifact`. A reload
loads and warms the new artifact beside the old one (on a worker thread), then swaps the reference in a single
assignment; requests that already took the old reference finish on it (it is freed when the last one drops
it). A bad artifact raises :class:`~index_builder.artifact.ArtifactError` and the old one keeps serving.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path

import numpy as np

from index_builder.artifact import Artifact, ModelLoader, load_artifact
from index_builder.inputs import trajectory_embeddings


def warm_up(artifact: Artifact) -> None:
    """One embedding + search so the first request does not pay lazy initialisation."""
    dim = artifact.library.embeddings.shape[1]
    q = np.zeros((1, dim), np.float32)
    q[0, 0] = 1.0
    artifact.search(q, 1)
    trajectory_embeddings(artifact.model, artifact.library.vectors[:1])


class ArtifactHolder:
    def __init__(self, model_loader: ModelLoader | None = None) -> None:
        self.model_loader = model_loader
        self._current: Artifact | None = None
        self._lock = asyncio.Lock()
        self.last_error: str | None = None
        self.on_swap: Callable[[Artifact], None] | None = None

    @property
    def current(self) -> Artifact | None:
        return self._current

    @property
    def ready(self) -> bool:
        return self._current is not None

    def load_sync(self, path: Path | str) -> Artifact:
        art = load_artifact(path, self.model_loader)
        warm_up(art)
        return art

    def swap(self, art: Artifact) -> Artifact | None:
        old, self._current = self._current, art  # the single reference swap
        if self.on_swap is not None:
            self.on_swap(art)
        return old

    async def reload(self, path: Path | str, executor: Executor) -> tuple[Artifact, Artifact | None]:
        """Load beside, warm, swap. Concurrent reloads are serialised. Returns (new, old)."""
        async with self._lock:
            loop = asyncio.get_running_loop()
            art = await loop.run_in_executor(executor, self.load_sync, path)
            old = self.swap(art)
            self.last_error = None
            return art, old
