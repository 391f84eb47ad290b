"""Prometheus metrics of one service instance (its own registry, so several apps can live in one process).

With several worker processes (``dme serve --workers N`` / ``DME_WORKERS``, as ``benchmarks/load_service.py
--workers N`` starts it) every worker keeps its own registry: ``/metrics`` then shows the counters of whichever
worker answered the scrape, not the sum (no prometheus-client multiprocess mode here).
"""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, ProcessCollector, generate_latest

LATENCY_BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
BATCH_BUCKETS = (1, 2, 4, 8, 16, 32, 64, 128, 256)


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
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
        self.batch_size = Histogram(
            "dme_batch_size", "Queries per micro-batch", buckets=BATCH_BUCKETS, registry=self.registry
        )
        self.library_size = Gauge("dme_library_size", "Trajectories in the served index", registry=self.registry)
        self.reloads = Counter("dme_reloads", "Artifact reloads by outcome", ["outcome"], registry=self.registry)
        ProcessCollector(registry=self.registry)  # process_cpu_seconds_total, resident memory, open fds

    def observe_stages(self, timings_ms: dict[str, float]) -> None:
        for stage, ms in timings_ms.items():
            if stage != "total":
                self.stage_seconds.labels(stage).observe(ms / 1000.0)

    def render(self) -> bytes:
        return generate_latest(self.registry)
