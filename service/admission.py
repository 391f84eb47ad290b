"""Admission by estimated wait: a request is refused (429 + ``Retry-After``) when the requests already in flight
on this worker would keep it waiting longer than a latency budget, not only when a fixed count is reached.

    pytest tests/service/test_admission.py

The estimate is ``ahead × s``: ``ahead`` = the requests of its class in flight when it arrives (scenes: the scene
requests, divided by the segmentation threads that serve them side by side; parts: every inference request), ``s`` =
an exponentially weighted mean of the per-request service time, each finished request contributing its own service
time divided by ``ahead + 1`` at its admission (a request admitted behind 30 others that took 60 ms says 2 ms per
request: the micro-batcher serves them together). Service time = from admission to the answer, less the time its
body took to arrive (a slow client holds a slot but costs no CPU). A request with nothing ahead is always admitted,
so the estimate keeps learning and an idle worker never refuses. The fixed caps (``DME_MAX_QUEUE``,
``DME_MAX_SCENE_QUEUE``) stay as the outer bound; ``DME_MAX_WAIT_MS=0`` turns the estimate off (caps only).
Shedding only helps clients that back off: a connection that comes back sooner than half its ``Retry-After``
(:class:`Patience`) is admitted on the caps alone, since refusing it again would only feed a retry storm.

Pure bookkeeping, no clock of its own: the caller passes the numbers, so the policy is tested deterministically.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ServiceTime:
    """Exponentially weighted mean of per-request service seconds (``alpha`` = weight of the newest sample)."""

    initial_s: float
    alpha: float = 0.2
    samples: int = 0
    mean_s: float = field(init=False)

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}")
        if self.initial_s < 0:
            raise ValueError(f"initial_s must be >= 0, got {self.initial_s}")
        self.mean_s = self.initial_s

    def observe(self, service_s: float, ahead: float) -> None:
        """One finished request: ``service_s`` seconds, admitted with ``ahead`` requests (of its class) in front."""
        if service_s < 0 or ahead < 0:
            raise ValueError(f"service_s and ahead must be >= 0, got {service_s}, {ahead}")
        per_request = service_s / (ahead + 1.0)
        # the first sample replaces the initial guess; later ones move the mean by alpha
        self.mean_s = per_request if self.samples == 0 else self.mean_s + self.alpha * (per_request - self.mean_s)
        self.samples += 1


@dataclass
class AdmissionPolicy:
    """Whether one more inference request may join this worker's queue (see the module docstring)."""

    max_in_flight: int
    max_scene_in_flight: int
    max_wait_s: float  # 0: no estimate, the caps only
    scene_parallel: int = 1  # scenes served side by side (segmentation threads)
    part: ServiceTime = field(default_factory=lambda: ServiceTime(0.002))
    scene: ServiceTime = field(default_factory=lambda: ServiceTime(0.2))

    def __post_init__(self) -> None:
        if self.max_in_flight < 1 or self.max_scene_in_flight < 1 or self.scene_parallel < 1:
            raise ValueError("max_in_flight, max_scene_in_flight and scene_parallel must be >= 1")
        if self.max_wait_s < 0:
            raise ValueError(f"max_wait_s must be >= 0, got {self.max_wait_s}")

    def ahead(self, scene: bool, in_flight: int, scene_in_flight: int) -> float:
        """The queue in front of a new request of this class, in units of its service time."""
        return scene_in_flight / self.scene_parallel if scene else float(in_flight)

    def estimated_wait_s(self, scene: bool, in_flight: int, scene_in_flight: int) -> float:
        est = self.scene if scene else self.part
        return self.ahead(scene, in_flight, scene_in_flight) * est.mean_s

    def refusal(self, scene: bool, in_flight: int, scene_in_flight: int, caps_only: bool = False) -> str | None:
        """None to admit, else why not (the 429's detail). ``in_flight`` counts every inference request in flight
        on this worker, ``scene_in_flight`` the scene requests among them; ``caps_only`` skips the wait estimate
        (a client that ignores ``Retry-After``: :class:`Patience`)."""
        if in_flight >= self.max_in_flight:
            return (
                f"this worker already has {in_flight} inference requests in flight (DME_MAX_QUEUE="
                f"{self.max_in_flight}); retry after the Retry-After seconds"
            )
        if scene and scene_in_flight >= self.max_scene_in_flight:
            return (
                f"this worker already has {scene_in_flight} scene requests in flight (DME_MAX_SCENE_QUEUE="
                f"{self.max_scene_in_flight}); retry after the Retry-After seconds"
            )
        if caps_only or self.max_wait_s <= 0 or self.ahead(scene, in_flight, scene_in_flight) == 0:
            return None
        wait = self.estimated_wait_s(scene, in_flight, scene_in_flight)
        if wait > self.max_wait_s:
            kind = "scene" if scene else "inference"
            return (
                f"estimated wait {wait * 1e3:.0f} ms behind the {kind} requests in flight on this worker exceeds "
                f"DME_MAX_WAIT_MS={self.max_wait_s * 1e3:g}; retry after the Retry-After seconds"
            )
        return None

    def observe(self, scene: bool, service_s: float, ahead: float) -> None:
        """A request answered: ``service_s`` of service, ``ahead`` as :meth:`ahead` said at its admission."""
        (self.scene if scene else self.part).observe(service_s, ahead)


@dataclass
class Patience:
    """Which connections ignore ``Retry-After``: one that sends its next request sooner than half the
    ``Retry-After`` of its last 429 is impatient, and shedding it only makes it ask again at once (a retry storm:
    the 429s then cost the event loop more than serving it would). Its requests are admitted on the caps alone.
    Keys are connections (client address and port); ``now`` is passed in (seconds, any monotonic clock)."""

    retry_after_s: float
    max_entries: int = 10_000
    _shed_at: dict[object, float] = field(default_factory=dict)

    def impatient(self, key: object, now: float) -> bool:
        """Whether ``key`` is back before half its ``Retry-After`` has passed since its last 429."""
        last = self._shed_at.get(key)
        return last is not None and now - last < self.retry_after_s / 2

    def shed(self, key: object, now: float) -> None:
        """``key`` was just answered 429."""
        if len(self._shed_at) >= self.max_entries:  # forget connections whose Retry-After has long passed
            horizon = now - 2 * self.retry_after_s
            self._shed_at = {k: t for k, t in self._shed_at.items() if t >= horizon}
            if len(self._shed_at) >= self.max_entries:
                self._shed_at.clear()
        self._shed_at[key] = now
