"""benchmarks/language_latency.py: unseen instructions, the alternating order of the paired requests, the summary.

pytest tests/benchmarks/test_language_latency.py
"""

from __future__ import annotations

import httpx
import pytest

from tests.benchmarks.conftest import load_benchmark

latency = load_benchmark("language_latency")


def test_unique_instructions_are_distinct_and_skip_the_given_ones() -> None:
    first = latency.unique_instructions(30, set())
    assert len(set(first)) == 30
    again = latency.unique_instructions(30, {first[0]})
    assert first[0] not in again and len(set(again)) == 30


def test_run_route_sends_each_text_to_both_servers_alternating_who_goes_first() -> None:
    order: list[tuple[str, str]] = []

    def handler(name: str):  # type: ignore[no-untyped-def]
        def answer(request: httpx.Request) -> httpx.Response:
            order.append((name, request.url.params["instruction"]))
            return httpx.Response(200, json={})

        return answer

    clients = {
        n: httpx.Client(base_url="http://x", transport=httpx.MockTransport(handler(n))) for n in ("bow", "minilm")
    }
    res = latency.run_route(clients, "/v1/infer/part", b"\0" * 12, {"k": "1"}, ["a", "b", "c"])
    assert order == [("bow", "a"), ("minilm", "a"), ("minilm", "b"), ("bow", "b"), ("bow", "c"), ("minilm", "c")]
    assert res["bow"]["n"] == res["minilm"]["n"] == 3 and len(res["raw_ms"]["minilm"]) == 3
    assert "minilm_minus_bow_median_ms" in res


def test_a_failed_request_is_an_error_not_a_latency() -> None:
    client = httpx.Client(base_url="http://x", transport=httpx.MockTransport(lambda r: httpx.Response(503)))
    with pytest.raises(RuntimeError, match="HTTP 503"):
        latency.timed_post(client, "/v1/infer", b"", {})


def test_summary_median_and_p90() -> None:
    s = latency.summary([float(x) for x in range(1, 11)])
    assert s == {"n": 10, "median_ms": 5.5, "p90_ms": pytest.approx(9.1), "mean_ms": 5.5}
