"""Client mistakes get 4xx with a message saying what to fix — never a 500.

pytest tests/service/test_errors.py
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import httpx
import numpy as np
import pytest
from dme_client import (
    BadRequestError,
    DMEClient,
    PayloadTooLargeError,
    UnauthorizedError,
    UnsupportedMediaTypeError,
    ValidationError,
)

from dme.data.types import DataError
from index_builder.errors import ArtifactMismatchError, BadInputError, NoCandidateError
from index_builder.scene_path import NoSegmentDatabaseError
from index_builder.testing import LINEAR_LOADER
from service.errors import NotReadyError, OverloadedError, install_error_handlers, status_of
from service.payloads import RequestError
from service.testing import serve_in_subprocess

PTS = (np.random.default_rng(0).normal(scale=0.03, size=(200, 3))).astype("<f4")
RAW = {"Content-Type": "application/octet-stream"}


def post(url: str, content: bytes, headers: dict[str, str], **params: object) -> httpx.Response:
    return httpx.post(url + "/v1/infer/part", content=content, headers=headers, params=params, timeout=30)


@pytest.mark.parametrize(
    ("content", "headers", "params", "status", "needle"),
    [
        (b"", RAW, {"instruction": "pull"}, 400, "body is empty"),
        (b"\x00" * 13, RAW, {"instruction": "pull"}, 400, "not a multiple of 12"),
        (np.array([[0, 0, np.nan], [1, 1, 1]], "<f4").tobytes(), RAW, {"instruction": "pull"}, 400, "NaN"),
        (np.zeros((4, 3), "<f4").tobytes(), RAW, {"instruction": "pull"}, 400, "same position"),
        (PTS.tobytes(), {"Content-Type": "image/png"}, {"instruction": "pull"}, 415, "is not supported"),
        (PTS.tobytes(), {}, {"instruction": "pull"}, 415, "Content-Type"),
        (PTS.tobytes(), RAW, {"instruction": "pull", "format": "stl"}, 415, "format='stl' is unknown"),
        (PTS.tobytes(), RAW, {"instruction": "   "}, 422, "instruction is empty"),
        (PTS.tobytes(), RAW, {"instruction": "?!"}, 422, "has no words"),
        (PTS.tobytes(), RAW, {}, 422, "missing 'instruction'"),
        (PTS.tobytes(), RAW, {"instruction": "pull", "k": 11}, 422, "top-k cap"),
        (PTS.tobytes(), RAW, {"instruction": "pull", "k": "two"}, 422, "not an integer"),
        (PTS.tobytes(), RAW, {"instruction": "pull", "frame": "1,2,3"}, 422, "expected 16"),
        (PTS.tobytes(), RAW, {"instruction": "pull", "frame": ",".join(["2"] * 16)}, 422, "last row"),
        (b"{not json", {"Content-Type": "application/json"}, {}, 400, "not valid JSON"),
        (b'{"instruction": "pull"}', {"Content-Type": "application/json"}, {}, 422, "missing field 'points'"),
        (b'{"points": [], "instruction": "pull"}', {"Content-Type": "application/json"}, {}, 400, "shape"),
        (b'{"points": [[1,2],[3,4]], "instruction": "pull"}', {"Content-Type": "application/json"}, {}, 400, "N×3"),
        (b'{"points": [["a","b","c"]], "instruction": "p"}', {"Content-Type": "application/json"}, {}, 400, "numbers"),
        (b"[1, 2]", {"Content-Type": "application/json"}, {}, 422, "JSON object"),
        (b"ply\nformat ascii 1.0\nend_header\n", {"Content-Type": "model/ply"}, {"instruction": "p"}, 400, "PLY"),
        (b"\x93NUMPY garbage", {"Content-Type": "application/x-npy"}, {"instruction": "p"}, 400, "npy"),
    ],
)
def test_bad_input_status_and_message(server: str, content, headers, params, status: int, needle: str) -> None:
    r = post(server, content, headers, **params)
    assert r.status_code == status, r.text
    assert needle.lower() in r.json()["detail"].lower(), r.json()["detail"]


def test_too_many_points_is_413(server: str) -> None:
    pts = np.random.default_rng(1).normal(size=(100_001, 3)).astype("<f4")  # limit 100000, body 1.2 MB < 2 MiB
    r = post(server, pts.tobytes(), RAW, instruction="pull")
    assert r.status_code == 413 and "100,000" in r.json()["detail"]


def test_oversized_body_refused_by_content_length(server: str) -> None:
    body = np.zeros((200_000, 3), "<f4").tobytes()  # 2.4 MB > 2 MiB limit
    with DMEClient(server, retries=0) as c, pytest.raises(PayloadTooLargeError, match="exceeds the limit"):
        c.infer_part(np.frombuffer(body, "<f4").reshape(-1, 3), "pull")


def test_oversized_streamed_body_refused_while_reading(server: str) -> None:
    sent = {"bytes": 0}

    def chunks() -> Iterator[bytes]:  # no Content-Length: chunked transfer, counted while streaming
        for _ in range(64):
            sent["bytes"] += 65536
            yield b"\x00" * 65536

    r = httpx.post(server + "/v1/infer/part?instruction=pull", content=chunks(), headers=RAW, timeout=30)
    assert r.status_code == 413 and "exceeds the limit" in r.json()["detail"]


def test_typed_client_errors_carry_the_server_message(server: str) -> None:
    with DMEClient(server, retries=0) as c:
        with pytest.raises(ValidationError, match="instruction is empty") as e:
            c.infer_part(PTS, " ")
        assert e.value.status == 422
        with pytest.raises(BadRequestError, match="NaN"):
            c.infer_part(np.array([[np.nan, 0, 0], [0, 0, 1]], np.float32), "pull")
        with pytest.raises(UnsupportedMediaTypeError, match="format='stl'"):
            c._send(
                replace(c._infer_part(PTS, "pull", 1, None, None), params=[("instruction", "x"), ("format", "stl")])
            )


def test_admin_needs_the_key(server: str) -> None:
    with DMEClient(server, retries=0, admin_api_key="wrong-key-000") as c, pytest.raises(UnauthorizedError):
        c.reload()
    r = httpx.post(server + "/v1/admin/reload")
    assert r.status_code == 401


@pytest.fixture(scope="module")
def keyed_server(artifacts: dict[str, Path]) -> Iterator[str]:
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_API_KEY": "infer-key-456"}
    with serve_in_subprocess(artifacts["a"], env) as url:
        yield url


def test_inference_key_and_disabled_admin(keyed_server: str) -> None:
    with DMEClient(keyed_server, retries=0) as c:
        assert c.health()  # liveness needs no key
        with pytest.raises(UnauthorizedError, match="API key"):
            c.infer_part(PTS, "pull")
        with pytest.raises(UnauthorizedError, match="API key"):
            c.index()
    with DMEClient(keyed_server, retries=0, api_key="infer-key-456", admin_api_key="anything-1") as c:
        assert len(c.infer_part(PTS, "pull").trajectories) == 1
        with pytest.raises(UnauthorizedError, match="admin routes are disabled") as e:
            c.reload()
        assert e.value.status == 403


@pytest.mark.parametrize(
    ("exc", "status"),
    [
        (BadInputError("up: must be a non-zero direction"), 422),
        (NoCandidateError("no part-sized segment found in the scene"), 422),
        (ArtifactMismatchError("decode=mbr: artifact v1 has no library DTW-MT matrix"), 422),
        (DataError("waypoint 3: quaternion is not unit length"), 422),
        (NotReadyError("the model and index are not loaded yet"), 503),
        (NoSegmentDatabaseError("artifact v1 has no segment database"), 503),
        (OverloadedError("this worker already has 8 inference requests in flight", 2), 429),
        (RequestError(413, "scene: 9 points is more than the limit of 8"), 413),
    ],
)
def test_mapping_of_each_error_kind_to_its_status(exc: Exception, status: int) -> None:
    from fastapi import FastAPI
    from fastapi.testclient import TestClient

    app = FastAPI()
    install_error_handlers(app)

    @app.get("/fail")
    async def fail() -> None:
        raise exc

    r = TestClient(app).get("/fail")
    assert r.status_code == status and r.json() == {"detail": str(exc)}
    assert r.headers.get("retry-after") == ("2" if isinstance(exc, OverloadedError) else None)


def test_mapping_leaves_other_exceptions_unmapped() -> None:
    assert status_of(RuntimeError("a bug")) == 500 and status_of(KeyError("x")) == 500
    assert status_of(NoCandidateError("none")) == 422  # by class, not by message
