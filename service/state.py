"""The served artifact generation and its atomic replacement.

:class:`ArtifactHolder` keeps one reference to the current :class:`~index_builder.artifact.Artifact`. A reload
loads and warms the new artifact beside the old one (on a worker thread), then swaps the reference in a single
assignment; requests that already took the old reference finish on it (it is freed when the last one drops
it). A bad artifact raises :class:`~index_builder.artifact.ArtifactError` and the old one keeps serving.

``ArtifactHolder(loader, precision="bf16")`` (the service passes ``DME_EMBED_PRECISION``) runs every loaded
model's query embedding at that precision (``LoadedModel.set_precision``); a precision the CPU or the model cannot
run is an ``ArtifactError`` (the artifact is refused, never silently served at another precision).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from index_builder.artifact import Artifact, ArtifactError, ModelLoader, load_artifact
from index_builder.inputs import trajectory_embeddings


def apply_precision(artifact: Artifact, precision: str) -> None:
    """Set the query-embedding precision of ``artifact.model``; recorded in ``artifact.extras["embed_precision"]``."""
    model = artifact.model
    if precision != "fp32":
        if not callable(getattr(model, "set_precision", None)):
            raise ArtifactError(
                f"{artifact.path}: DME_EMBED_PRECISION={precision}, but the model ({type(model).__name__}) has no "
                "reduced-precision mode; use fp32"
            )
        try:
            model.set_precision(precision)
        except (ValueError, TypeError) as exc:
            raise ArtifactError(f"{artifact.path}: DME_EMBED_PRECISION={precision} refused: {exc}") from exc
    artifact.extras["embed_precision"] = str(getattr(model, "precision", precision))


def warm_up(artifact: Artifact) -> None:
    """One embedding + search so the first request does not pay lazy initialisation."""
    dim = artifact.library.embeddings.shape[1]
    q = np.zeros((1, dim), np.float32)
    q[0, 0] = 1.0
    artifact.search(q, 1)
    trajectory_embeddings(artifact.model, artifact.library.vectors[:1])


class ArtifactHolder:
    def __init__(
        self,
        model_loader: ModelLoader | None = None,
        precision: str = "fp32",
        decode: str = "argmax",
        fusion_language: str | None = None,
        motion_intent: bool = False,
    ) -> None:
        self.model_loader = model_loader
        self.precision = precision
        self.decode = decode  # the server's default decoding: an artifact that cannot run it is refused
        # the server's default language fusion is on: the library's instruction vectors are made before serving
        self.fusion_language = fusion_language
        # the server's default motion-intent term is on: the library's intent classifier is fitted before serving
        self.motion_intent = motion_intent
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
        loaded: Future[Any] | None = None
        needs_encoder = self.fusion_language in ("minilm", "both") or self.motion_intent
        if needs_encoder:  # the sentence encoder loads (~5 s) beside the artifact
            from dme.language_encoder import embed_texts

            with ThreadPoolExecutor(1, thread_name_prefix="dme-encoder") as encoder:
                loaded = encoder.submit(embed_texts, ["warm up"])
                art = self._load(path)
        else:
            art = self._load(path)
        if loaded is not None:
            try:
                loaded.result()
            except Exception as exc:  # an encoder that cannot load refuses the artifact, with the reason
                raise ArtifactError(
                    f"DME_LANG_FUSION with DME_FUSION_LANGUAGE={self.fusion_language} or DME_MOTION_INTENT: the "
                    f"sentence encoder did not load ({type(exc).__name__}: {exc}); install the project's encoder, or "
                    "use DME_FUSION_LANGUAGE=bow and DME_MOTION_INTENT=0"
                ) from exc
        if self.fusion_language is not None:
            from index_builder.language_fusion import prepare

            prepare(art, self.fusion_language)
        if self.motion_intent:
            from index_builder import motion_intent

            motion_intent.prepare(art)
        return art

    def _load(self, path: Path | str) -> Artifact:
        art = load_artifact(path, self.model_loader)
        if self.decode == "mbr" and art.dtw is None:
            raise ArtifactError(
                f"{art.path}: DME_DECODE=mbr, but the artifact has no library DTW-MT matrix (dtw_mt.npy); rebuild it "
                "with dme build-index, or serve it with DME_DECODE=argmax"
            )
        apply_precision(art, self.precision)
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
