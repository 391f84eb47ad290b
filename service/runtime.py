"""Everything one running service owns: settings, the artifact holder, executors, the micro-batcher, metrics."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from dme.utils.warm_kernels import warm_grid_kernels
from index_builder.artifact import Artifact, ModelLoader
from service import reload_sync
from service.admission import AdmissionPolicy, Patience
from service.batching import MicroBatcher
from service.config import Settings
from service.frames import SpeedModel
from service.metrics import Metrics
from service.pipeline import Pipeline
from service.state import ArtifactHolder

log = logging.getLogger("dme.service")


def pin_threads(settings: Settings) -> None:
    """Fix torch's, FAISS's (OpenMP) and Open3D's thread use so they do not oversubscribe the cores."""
    os.environ.setdefault("OMP_NUM_THREADS", str(settings.faiss_threads))
    import faiss
    import torch

    torch.set_num_threads(settings.torch_threads)
    with contextlib.suppress(RuntimeError):  # already set in this process (e.g. a second app in tests)
        torch.set_num_interop_threads(1)
    faiss.omp_set_num_threads(settings.faiss_threads)


def resolve_loader(spec: str) -> ModelLoader:
    """``"package.module:function"`` → the function."""
    import importlib

    module, sep, name = spec.partition(":")
    if not sep:
        raise ValueError(f"DME_MODEL_LOADER {spec!r}: expected 'module:function'")
    return getattr(importlib.import_module(module), name)


@dataclass(eq=False)
class Runtime:
    settings: Settings
    model_loader: ModelLoader | None = None
    metrics: Metrics = field(default_factory=Metrics)

    def __post_init__(self) -> None:
        if self.model_loader is None and self.settings.model_loader:
            self.model_loader = resolve_loader(self.settings.model_loader)
        self.in_flight = 0  # inference requests being served (counted by the routes)
        self.scene_in_flight = 0  # of those, scene requests
        self.max_in_flight, self.max_scene_in_flight = self.settings.queue_limits()
        self.admission = AdmissionPolicy(
            self.max_in_flight,
            self.max_scene_in_flight,
            self.settings.max_wait_ms / 1000.0,
            scene_parallel=self.settings.segmentation_workers,
        )
        self.patience = Patience(float(self.settings.retry_after_s))  # who ignores Retry-After
        s = self.settings
        self.speed = SpeedModel(s.waypoint_speed_m_s, s.waypoint_angular_speed_rad_s, s.gripper_change_s)
        self.grids_warm = False  # the grid kernels compiled / loaded from numba's cache (see start)
        fusion = s.fusion_language if s.lang_fusion > 0 else None
        self.holder = ArtifactHolder(self.model_loader, s.embed_precision, s.decode, fusion, s.motion_intent > 0)
        self.holder.on_swap = self._on_swap
        # several workers: the artifact published by a reload on any of them (service.reload_sync)
        shared = reload_sync.state_dir()
        self.reload_sync = reload_sync.ReloadSync(shared) if shared is not None else None
        self._follow_task: asyncio.Task[None] | None = None
        # one thread runs every embedding + search batch (torch/FAISS use their own pinned pools inside it)
        self.compute_executor = ThreadPoolExecutor(1, thread_name_prefix="dme-compute")
        # input preparation (grids) and segmentation (Open3D): sized by DME_SEGMENTATION_WORKERS
        self.cpu_executor = ThreadPoolExecutor(self.settings.segmentation_workers, thread_name_prefix="dme-cpu")
        self.loader_executor = ThreadPoolExecutor(1, thread_name_prefix="dme-loader")
        self.batcher = MicroBatcher(
            self.compute_executor,
            max_batch=self.settings.batch_max_size,
            max_delay_s=self.settings.batch_max_delay_ms / 1000.0,
            on_batch=self.metrics.batch_size.observe,
            in_flight=lambda: self.in_flight,
        )

    def _on_swap(self, art: Artifact) -> None:
        self.metrics.library_size.set(len(art.library))
        log.info("serving artifact %s (%d trajectories) from %s", art.version, len(art.library), art.path)

    async def start(self) -> None:
        pin_threads(self.settings)
        await self.batcher.start()
        # the grid kernels compile (or load from numba's cache) on a worker thread while the artifact loads; the
        # server listens only after both, so no request ever waits for a compile (seconds in a fresh container)
        warm = asyncio.get_running_loop().run_in_executor(self.cpu_executor, warm_grid_kernels)
        path = self.settings.artifact
        published = self.reload_sync.published() if self.reload_sync is not None else None
        if published is not None:  # started (or restarted) after a reload: serve what the others serve
            path = published.artifact
        try:
            await self.holder.reload(path, self.loader_executor)
        except Exception as exc:  # start anyway: /healthz answers, /readyz says why it is not ready
            self.holder.last_error = str(exc)
            log.error("could not load artifact %s: %s", path, exc)
        if self.reload_sync is not None:
            current = self.holder.current
            self.reload_sync.acknowledge(
                published.seq if published else 0, current.version if current else None, self.holder.last_error
            )
            self._follow_task = asyncio.create_task(
                self.reload_sync.follow(self._current_version, self._follow_reload, self.settings.reload_poll_s)
            )
        try:
            await warm
            self.grids_warm = True
        except Exception as exc:  # the kernels then compile on first use, on the worker threads (never the loop)
            log.warning("grid kernel warm-up failed: %s", exc)

    def _current_version(self) -> str | None:
        current = self.holder.current
        return current.version if current is not None else None

    async def _follow_reload(self, path: str) -> str:
        """Load and swap the artifact another worker published (the reload route's own path, without HTTP)."""
        try:
            art, _ = await self.holder.reload(path, self.loader_executor)
        except Exception:
            self.metrics.reloads.labels("refused").inc()
            raise
        self.metrics.reloads.labels("ok").inc()
        return art.version

    def queue_full(self, scene: bool, client: object = None) -> str | None:
        """Why one more inference request (a scene one with ``scene``) must wait its turn elsewhere, or None: a cap
        reached or the estimated wait over ``DME_MAX_WAIT_MS`` (:class:`service.admission.AdmissionPolicy`); the
        caps alone for a ``client`` (connection) back sooner than its ``Retry-After`` allowed (``Patience``)."""
        now = time.monotonic()
        if isinstance(client, list):  # ASGI allows [host, port] as a list (Starlette's test client sends one)
            client = tuple(client)
        caps_only = client is not None and self.patience.impatient(client, now)
        reason = self.admission.refusal(scene, self.in_flight, self.scene_in_flight, caps_only)
        if reason is not None and client is not None:
            self.patience.shed(client, now)
        return reason

    def admitted_behind(self, scene: bool) -> float:
        """The queue in front of a request being admitted now (pass it to :meth:`observe_service`)."""
        return self.admission.ahead(scene, self.in_flight, self.scene_in_flight)

    def observe_service(self, scene: bool, ahead: float, started_s: float, body_ms: float) -> None:
        """An answered request: admitted at ``started_s`` (perf_counter) behind ``ahead``, its body took ``body_ms``."""
        self.admission.observe(scene, max(0.0, time.perf_counter() - started_s - body_ms / 1000.0), ahead)

    def pipeline(self, artifact: Artifact) -> Pipeline:
        """The inference pipeline for a request admitted with ``artifact`` (the one :meth:`current` gave it)."""
        s = self.settings
        return Pipeline(
            artifact, self.batcher, self.cpu_executor, self.cpu_executor, self.speed, self.inline_part_points(),
            s.mbr_temperature, s.open3d_threads(), s.refine, s.decode, s.lang_fusion, s.fusion_language,
            s.motion_intent, s.fit_grasp,
        )  # fmt: skip

    def inline_part_points(self) -> int:
        """The largest part whose inputs are computed on the event loop (0 when the kernels' warm-up failed)."""
        return self.settings.inline_part_points if self.grids_warm else 0

    async def stop(self) -> None:
        if self._follow_task is not None:
            self._follow_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._follow_task
        await self.batcher.stop()
        for ex in (self.compute_executor, self.cpu_executor, self.loader_executor):
            ex.shutdown(wait=False, cancel_futures=True)
