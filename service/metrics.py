"""Prometheus metrics of one service instance (its own registry, so several apps can live in one process).

With several worker processes (``dme serve --workers N`` / ``DME_WORKERS``) the supervisor creates a temporary
``PROMETHEUS_MULTIPROC_DIR`` (removed when it exits) before the workers start: prometheus-client's multiprocess
mode then keeps every worker's samples in files there, and ``/metrics`` — whichever worker answers — reports
counters and histograms summed over all workers (``MultiProcessCollector``) and ``dme_library_size`` as the
most recently set value. Per-process metrics (``process_cpu_seconds_total``, memory) are only exposed by a single
worker (multiprocess mode has no such collector).
"""

from __future__ import annotations

import os

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, ProcessCollector, generate_latest
from prometheus_client.multiprocess import MultiProcessCollector

LATENCY_BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
BATCH_BUCKETS = (1, 2, 4, 8, 16, 32, 64, 128, 256)
MULTIPROC_ENV = "PROMETHEUS_MULTIPROC_DIR"


def multiprocess_dir() -> str | None:
    """The multiprocess directory in use (set by the supervisor of several workers), or None."""
    return os.environ.get(MULTIPROC_ENV) or os.environ.get(MULTIPROC_ENV.lower()) or None


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.multiprocess = multiprocess_dir() is not None
        self.stage_seconds = Histogram(
            "dme_stage_seconds",
            "Latency of one pipeline stage (parse, segmentation, ranking, inputs, embed_search, respond)",
            ["stage"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.request_seconds = Histogram(
            "dme_request_seconds",
            "Request latency by route",
            ["route"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.requests = Counter(
            "dme_requests", "Requests by route and status code", ["route", "status"], registry=self.registry
        )
        self.shed = Counter(
            "dme_shed",
            "Inference requests refused with 429 because the worker's queue was full (DME_MAX_QUEUE), by route",
            ["route"],
            registry=self.registry,
        )
        self.batch_size = Histogram(
            "dme_batch_size", "Queries per micro-batch", buckets=BATCH_BUCKETS, registry=self.registry
        )
        self.library_size = Gauge(
            "dme_library_size",
            "Trajectories in the served index",
            registry=self.registry,
            multiprocess_mode="mostrecent",
        )
        self.reloads = Counter("dme_reloads", "Artifact reloads by outcome", ["outcome"], registry=self.registry)
        if not self.multiprocess:
            ProcessCollector(registry=self.registry)  # process_cpu_seconds_total, resident memory, open fds

    def observe_stages(self, timings_ms: dict[str, float]) -> None:
        for stage, ms in timings_ms.items():
            if stage != "total":
                self.stage_seconds.labels(stage).observe(ms / 1000.0)

    def render(self) -> bytes:
        """The exposition text: this instance's registry, or in multiprocess mode the sum over all workers."""
        if not self.multiprocess:
            return generate_latest(self.registry)
        registry = CollectorRegistry()
        MultiProcessCollector(registry)
        return generate_latest(registry)
