"""benchmarks/overload.py helpers: the setting syntax and the raw HTTP/1.1 answer reader (no server).

pytest tests/benchmarks/test_overload.py
"""

from __future__ import annotations

import asyncio

import pytest

from tests.benchmarks.conftest import load_benchmark

load_benchmark("load_service")  # overload.py imports it by its bare name
overload = load_benchmark("overload")


def test_settings_parse_and_bad_ones_are_refused() -> None:
    assert overload.parse_setting("before=DME_MAX_WAIT_MS=0") == ("before", {"DME_MAX_WAIT_MS": "0"})
    assert overload.parse_setting("after=") == ("after", {})
    assert overload.parse_setting("x=DME_A=1,DME_B=2") == ("x", {"DME_A": "1", "DME_B": "2"})
    for bad in ("noequals", "=DME_A=1", "x=MAX_WAIT=1", "x=DME_A"):
        with pytest.raises(SystemExit, match="--setting"):
            overload.parse_setting(bad)


def read(data: bytes) -> tuple[int, dict[str, str], bytes]:
    async def go() -> tuple[int, dict[str, str], bytes]:
        reader = asyncio.StreamReader()
        reader.feed_data(data)
        reader.feed_eof()
        status, headers = await overload.read_response(reader)
        return status, headers, await reader.read()

    return asyncio.run(go())


def test_read_response_takes_one_answer_and_leaves_the_next() -> None:
    first = b"HTTP/1.1 429 Too Many Requests\r\nRetry-After: 1\r\ncontent-length: 5\r\n\r\nhello"
    second = b"HTTP/1.1 200 OK\r\ncontent-length: 2\r\n\r\n{}"
    status, headers, rest = read(first + second)
    assert status == 429 and headers["retry-after"] == "1"
    assert rest == second


def test_read_response_on_a_closed_connection_raises() -> None:
    with pytest.raises(ConnectionError):
        read(b"")
    with pytest.raises(asyncio.IncompleteReadError):
        read(b"HTTP/1.1 200 OK\r\ncontent-length: 10\r\n\r\nshort")


def test_the_request_carries_the_body_and_the_query() -> None:
    req = overload.http_request("http://127.0.0.1:9/", "/v1/infer/part", b"\x00" * 12, {"instruction": "pull it"})
    head, _, body = req.partition(b"\r\n\r\n")
    assert head.startswith(b"POST /v1/infer/part?instruction=pull+it HTTP/1.1\r\n")
    assert b"Content-Length: 12" in head and body == b"\x00" * 12
