"""Admission by estimated wait (service.admission): deterministic, the numbers are passed in, no clock.

pytest tests/service/test_admission.py
"""

from __future__ import annotations

import pytest

from service.admission import AdmissionPolicy, Patience, ServiceTime
from service.config import Settings
from service.runtime import Runtime


def policy(**kw: object) -> AdmissionPolicy:
    args: dict[str, object] = {"max_in_flight": 128, "max_scene_in_flight": 4, "max_wait_s": 0.05}
    return AdmissionPolicy(**{**args, **kw})  # type: ignore[arg-type]


def test_service_time_is_per_request_of_the_queue_and_weighted_towards_recent() -> None:
    st = ServiceTime(initial_s=0.002, alpha=0.5)
    assert st.mean_s == 0.002
    st.observe(0.060, ahead=29)  # 30 served together in 60 ms: 2 ms each; the first sample replaces the guess
    assert st.mean_s == pytest.approx(0.002)
    st.observe(0.010, ahead=0)  # alone: 10 ms
    assert st.mean_s == pytest.approx(0.006)
    assert st.samples == 2
    with pytest.raises(ValueError, match=">= 0"):
        st.observe(-1.0, 0)
    with pytest.raises(ValueError, match="alpha"):
        ServiceTime(0.1, alpha=0.0)


def test_part_admitted_while_the_estimated_wait_fits_the_budget() -> None:
    p = policy()
    p.observe(False, 0.004, ahead=0)  # 4 ms per part request
    assert p.estimated_wait_s(False, 12, 0) == pytest.approx(0.048)
    assert p.refusal(False, in_flight=12, scene_in_flight=0) is None  # 48 ms ≤ 50 ms
    reason = p.refusal(False, in_flight=13, scene_in_flight=0)  # 52 ms
    assert reason is not None and "estimated wait 52 ms" in reason and "DME_MAX_WAIT_MS=50" in reason


def test_a_request_with_nothing_ahead_is_always_admitted() -> None:
    p = policy()
    p.observe(True, 5.0, ahead=0)  # one very slow scene: the estimate alone would refuse everything
    p.observe(False, 5.0, ahead=0)
    assert p.refusal(True, in_flight=0, scene_in_flight=0) is None
    assert p.refusal(False, in_flight=0, scene_in_flight=0) is None
    assert p.refusal(True, in_flight=1, scene_in_flight=1) is not None


def test_scenes_queue_behind_scenes_shared_over_the_segmentation_threads() -> None:
    p = policy(scene_parallel=2, max_wait_s=0.25)
    p.observe(True, 0.2, ahead=0)  # 200 ms per scene
    assert p.ahead(True, in_flight=9, scene_in_flight=2) == 1.0  # the parts in flight do not count for a scene
    assert p.refusal(True, in_flight=9, scene_in_flight=2) is None  # 1 × 200 ms
    assert p.refusal(True, in_flight=9, scene_in_flight=3) is not None  # 1.5 × 200 ms = 300 ms
    p.observe(True, 0.4, ahead=1.0)  # behind one: 400 ms → 200 ms per scene, the estimate holds
    assert p.scene.mean_s == pytest.approx(0.2)


def test_the_caps_still_bound_the_queue_and_zero_budget_means_caps_only() -> None:
    p = policy(max_in_flight=3, max_scene_in_flight=1, max_wait_s=0.0)
    p.observe(False, 10.0, ahead=0)  # no estimate: even slow requests do not refuse
    assert p.refusal(False, 2, 0) is None
    assert "DME_MAX_QUEUE=3" in (p.refusal(False, 3, 0) or "")
    assert "DME_MAX_SCENE_QUEUE=1" in (p.refusal(True, 1, 1) or "")
    assert p.refusal(True, 1, 0) is None
    q = policy(max_in_flight=3)
    assert "DME_MAX_QUEUE=3" in (q.refusal(False, 3, 0) or "")  # the cap first, whatever the estimate


def test_the_estimate_recovers_when_the_service_gets_faster() -> None:
    p = policy()
    p.observe(False, 0.5, ahead=0)  # a slow spell
    assert p.refusal(False, 1, 0) is not None
    for _ in range(30):  # requests alone keep being admitted and teach the estimate the faster service
        assert p.refusal(False, 0, 0) is None
        p.observe(False, 0.002, ahead=0)
    assert p.refusal(False, 15, 0) is None  # 0.5 s · 0.8³⁰ + 2 ms ≈ 2.6 ms each


def test_a_connection_back_before_its_retry_after_is_admitted_on_the_caps_alone() -> None:
    pat = Patience(retry_after_s=1.0)
    conn, other = ("127.0.0.1", 5001), ("127.0.0.1", 5002)
    assert not pat.impatient(conn, now=10.0)  # never shed
    pat.shed(conn, now=10.0)
    assert pat.impatient(conn, now=10.2)  # back after 0.2 s of a 1-s Retry-After: ignores it
    assert not pat.impatient(conn, now=10.6)  # honoured it (within timer slack)
    assert not pat.impatient(other, now=10.2)
    p = policy(max_in_flight=5)
    p.observe(False, 1.0, ahead=0)  # the estimate alone refuses anything queued
    assert p.refusal(False, 2, 0) is not None
    assert p.refusal(False, 2, 0, caps_only=True) is None
    assert "DME_MAX_QUEUE=5" in (p.refusal(False, 5, 0, caps_only=True) or "")  # the caps still hold


def test_patience_forgets_old_connections_when_full() -> None:
    pat = Patience(retry_after_s=1.0, max_entries=3)
    for i in range(3):
        pat.shed(i, now=0.0)
    pat.shed("new", now=5.0)  # full: the three older than 2 × Retry-After are dropped
    assert len(pat._shed_at) == 1 and pat.impatient("new", now=5.1)


def test_runtime_sheds_a_patient_client_but_admits_an_impatient_one_on_the_caps() -> None:
    rt = Runtime(Settings(max_wait_ms=25.0, max_queue=50, retry_after_s=1))
    try:
        rt.admission.observe(False, 1.0, ahead=0)  # 1 s per request: any queue is over the budget
        rt.in_flight = 3
        client = ("10.0.0.1", 40000)
        assert rt.queue_full(False, client) is not None  # shed, and remembered
        assert rt.queue_full(False, client) is None  # straight back: a retry storm is not fed
        assert rt.queue_full(False, ("10.0.0.2", 1)) is not None  # another client is still shed
    finally:
        for ex in (rt.compute_executor, rt.cpu_executor, rt.loader_executor):
            ex.shutdown(wait=False)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="max_wait_s"):
        policy(max_wait_s=-1.0)
    with pytest.raises(ValueError, match="scene_parallel"):
        policy(scene_parallel=0)


def test_runtime_takes_its_policy_from_the_settings() -> None:
    rt = Runtime(Settings(max_wait_ms=80.0, max_queue=7, max_scene_queue=2, segmentation_workers=3))
    try:
        a = rt.admission
        assert (a.max_in_flight, a.max_scene_in_flight, a.max_wait_s, a.scene_parallel) == (7, 2, 0.08, 3)
        rt.in_flight, rt.scene_in_flight = 7, 0
        assert "DME_MAX_QUEUE=7" in (rt.queue_full(False) or "")
        rt.in_flight, rt.scene_in_flight = 2, 1
        assert rt.admitted_behind(True) == pytest.approx(1 / 3)
        assert rt.admitted_behind(False) == 2.0
        assert Settings().max_wait_ms == 25.0
    finally:
        for ex in (rt.compute_executor, rt.cpu_executor, rt.loader_executor):
            ex.shutdown(wait=False)
