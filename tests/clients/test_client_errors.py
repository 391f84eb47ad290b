"""dme-client error mapping and retry policy: every status the service documents → its own typed exception
carrying the server's message; retries only on connection failures, 503 and 429 (honouring ``Retry-After``).
Mock transports for the policy, a real uvicorn process for the server's own answers.

    pytest tests/clients/test_client_errors.py
"""

from __future__ import annotations

import asyncio
import email.utils
import shutil
import time
from collections.abc import Callable, Iterator

import dme_client
import httpx
import numpy as np
import pytest
from dme_client import (
    AsyncDMEClient,
    BadGatewayError,
    BadRequestError,
    DMEClient,
    DMEConnectionError,
    DMEServerError,
    DMETimeoutError,
    ForbiddenError,
    InternalServerError,
    NotFoundError,
    PayloadTooLargeError,
    RequestTimeoutError,
    ServiceUnavailableError,
    UnauthorizedError,
    UnsupportedMediaTypeError,
    ValidationError,
)
from dme_client.client import _Req, retry_after_s
from dme_client.errors import BY_STATUS, error_for

# the contract, written out independently of BY_STATUS (and each class exported by the package)
NAMES = "BadRequest Unauthorized Forbidden NotFound RequestTimeout PayloadTooLarge UnsupportedMediaType Validation"
NAMES += " TooManyRequests InternalServer BadGateway ServiceUnavailable GatewayTimeout"
STATUSES = (400, 401, 403, 404, 408, 413, 415, 422, 429, 500, 502, 503, 504)
EXPECTED = {s: getattr(dme_client, n + "Error") for s, n in zip(STATUSES, NAMES.split(), strict=True)}


def counting(respond: Callable[[httpx.Request, int], httpx.Response]) -> tuple[httpx.MockTransport, list[float]]:
    """A mock transport calling ``respond(request, n)`` (n = 1, 2, ...) and recording each call's time."""
    calls: list[float] = []

    def handler(req: httpx.Request) -> httpx.Response:
        calls.append(time.monotonic())
        return respond(req, len(calls))

    return httpx.MockTransport(handler), calls


@pytest.mark.parametrize("status", sorted(EXPECTED))
def test_each_status_raises_its_type_with_the_server_message(status: int) -> None:
    retried = status in (429, 503)
    transport, calls = counting(lambda r, n: httpx.Response(status, json={"detail": f"what to fix ({status})"}))
    c = DMEClient("http://x", transport=transport, retries=2, backoff_s=0.001)
    with c, pytest.raises(EXPECTED[status]) as e:
        c.trajectory(1)
    assert type(e.value) is EXPECTED[status]
    assert e.value.status == status and e.value.message == f"what to fix ({status})"
    assert str(e.value) == f"HTTP {status}: what to fix ({status})"
    assert len(calls) == (3 if retried else 1)  # only 429/503 are retried


def test_unlisted_statuses_fall_back_by_class() -> None:
    assert type(error_for(599, "m")) is InternalServerError  # any other 5xx: a server failure
    assert type(error_for(418, "m")) is DMEServerError
    assert issubclass(ForbiddenError, UnauthorizedError)  # `except UnauthorizedError` still catches 403
    assert all(issubclass(c, DMEServerError) for c in BY_STATUS.values())
    # a non-JSON error body (a proxy's HTML page) keeps its text as the message
    t = httpx.MockTransport(lambda r: httpx.Response(502, text="<html>bad gateway</html>"))
    with DMEClient("http://x", transport=t) as c, pytest.raises(BadGatewayError, match="bad gateway"):
        c.index()


def test_every_error_status_the_service_documents_has_its_own_type() -> None:
    from service.config import Settings
    from service.main import create_app

    spec = create_app(Settings(artifact="/nonexistent")).openapi()
    documented = {
        int(code)
        for path in spec["paths"].values()
        for op in path.values()
        for code in op.get("responses", {})
        if code.isdigit() and int(code) >= 400
    }
    assert {400, 413, 422, 503} <= documented
    missing = sorted(s for s in documented if s not in BY_STATUS)
    assert missing == [], f"service statuses without a client exception: {missing}"


def test_retry_after_is_honoured_and_capped() -> None:
    def respond(r: httpx.Request, n: int) -> httpx.Response:
        if n == 1:
            return httpx.Response(429, headers={"Retry-After": "0.3"}, json={"detail": "slow down"})
        return httpx.Response(200, json={"status": "ok"})

    transport, calls = counting(respond)
    with DMEClient("http://x", transport=transport, backoff_s=0.001) as c:
        assert c.health()
    assert len(calls) == 2 and calls[1] - calls[0] >= 0.29  # waited Retry-After, not the 1 ms back-off

    long = httpx.Response(503, headers={"Retry-After": "3600"}, json={"detail": "maintenance"})
    transport, calls = counting(lambda r, n: long)
    c = DMEClient("http://x", transport=transport, backoff_s=0.001, max_retry_after_s=30)
    with c, pytest.raises(ServiceUnavailableError, match="maintenance") as e:
        c.index()
    assert len(calls) == 1 and e.value.retry_after == 3600.0  # longer than the cap: raised at once


def test_retry_after_formats() -> None:
    def resp(v: str) -> httpx.Response:
        return httpx.Response(503, headers={"Retry-After": v})

    now = 1_800_000_000.0
    assert retry_after_s(resp("7")) == 7.0
    assert retry_after_s(resp(email.utils.formatdate(now + 12, usegmt=True)), now=now) == pytest.approx(12.0)
    assert retry_after_s(resp(email.utils.formatdate(now - 50, usegmt=True)), now=now) == 0.0
    assert retry_after_s(resp("soon")) is None
    assert retry_after_s(httpx.Response(503)) is None


def test_transport_failures() -> None:
    # a read timeout is not retried (the server may still be working) and is typed
    def slow(r: httpx.Request, n: int) -> httpx.Response:
        raise httpx.ReadTimeout("timed out", request=r)

    transport, calls = counting(slow)
    c = DMEClient("http://x", transport=transport, retries=3, backoff_s=0.001)
    with c, pytest.raises(DMETimeoutError, match=r"no answer within 30\.0 s"):
        c.infer_part(np.zeros((2, 3)), "pull")
    assert len(calls) == 1

    # a connect timeout and a reset connection are retried
    def flaky(r: httpx.Request, n: int) -> httpx.Response:
        if n == 1:
            raise httpx.ConnectTimeout("connect timed out", request=r)
        if n == 2:
            raise httpx.RemoteProtocolError("peer closed", request=r)
        return httpx.Response(200, json={"status": "ok"})

    transport, calls = counting(flaky)
    with DMEClient("http://x", transport=transport, retries=3, backoff_s=0.001) as c:
        assert c.health()
    assert len(calls) == 3
    # a URL httpx cannot use is not retried
    with DMEClient("localhost:8000", retries=3, backoff_s=0.5) as c:
        t0 = time.monotonic()
        with pytest.raises(DMEConnectionError):
            c.health()
        assert time.monotonic() - t0 < 0.4


def test_async_client_maps_and_retries_the_same_way() -> None:
    def respond(r: httpx.Request, n: int) -> httpx.Response:
        if n == 1:
            raise httpx.ConnectError("refused", request=r)
        if n == 2:
            return httpx.Response(429, json={"detail": "busy"})
        return httpx.Response(408, json={"detail": "body not received within 30 s"})

    transport, calls = counting(respond)

    async def run() -> RequestTimeoutError:
        async with AsyncDMEClient("http://x", transport=transport, backoff_s=0.001) as c:
            with pytest.raises(RequestTimeoutError) as e:
                await c.infer_part(np.zeros((2, 3)), "pull")
            assert not await c.ready()  # the 408 transport says "not ready" on /readyz too
            return e.value

    err = asyncio.run(run())
    assert err.status == 408 and "30 s" in err.message and len(calls) == 4


# ---------------------------------------------------------------------------------------------- real server

API_KEY = "client-test-key-1"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    from index_builder.testing import LINEAR_LOADER, build_tiny_artifact
    from service.testing import serve_in_subprocess

    root = tmp_path_factory.mktemp("client-errors")
    good, broken = root / "good", root / "broken"
    build_tiny_artifact(good, seed=0, segments=False)
    shutil.copytree(good, broken)
    (broken / "index.faiss").write_bytes(b"not an index")  # fails its checksum: live, never ready
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_API_KEY": API_KEY, "DME_MAX_POINTS": "1000"}
    with (
        serve_in_subprocess(good, env, log_path=root / "good.log") as url,
        serve_in_subprocess(broken, env, wait_ready=False, log_path=root / "broken.log") as url_broken,
    ):
        yield {"url": url, "broken": url_broken}


def test_real_server_errors_are_typed_with_its_messages(served: dict[str, str]) -> None:
    pts = np.random.default_rng(0).normal(scale=0.03, size=(200, 3))
    with DMEClient(served["url"], api_key=API_KEY, admin_api_key=API_KEY, retries=0) as c:
        assert c.infer_part(pts, "pull the handle").best is not None  # the control: a good request works
        with pytest.raises(BadRequestError, match="NaN or infinite"):
            c.infer_part(np.full((10, 3), np.nan), "pull the handle")
        with pytest.raises(NotFoundError) as nf:
            c.trajectory(99_999)
        assert "99999" in nf.value.message
        with pytest.raises(PayloadTooLargeError, match="1,000"):
            c.infer_part(np.random.default_rng(1).normal(size=(1001, 3)), "pull the handle")
        with pytest.raises(ValidationError, match="instruction"):
            c.infer_part(pts, "   ")
        with pytest.raises(UnsupportedMediaTypeError, match="application/x-npy"):
            c._send(
                _Req(
                    "POST", "/v1/infer/part", [("instruction", "pull")], b"\x89PNG", None, {"Content-Type": "image/png"}
                )
            )
        with pytest.raises(ForbiddenError, match="DME_ADMIN_API_KEY"):
            c.reload()
    with DMEClient(served["url"], retries=0) as anonymous, pytest.raises(UnauthorizedError, match="API key"):
        anonymous.index()
    with DMEClient(served["broken"], api_key=API_KEY, retries=2, backoff_s=0.01) as c:
        assert c.health() and not c.ready()
        with pytest.raises(ServiceUnavailableError, match="not loaded"):
            c.index()
