"""Bad input through the real HTTP path (a uvicorn child process): each case gets its documented 4xx with a
message saying what to fix, nothing is unpickled, oversized and slow bodies are cut off without being read
whole, and the service keeps answering other clients throughout.

    pytest tests/reliability/test_bad_input.py
"""

from __future__ import annotations

import io
import json
import pickle
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import numpy as np
import pytest

from dme.geometry.pointcloud_io import pcd_bytes, ply_bytes
from index_builder.testing import LINEAR_LOADER
from service.testing import serve_in_subprocess

LIMIT = 4 * 1024 * 1024  # DME_MAX_BODY_BYTES of the server under test
MAX_POINTS = 200_000  # DME_MAX_POINTS
BODY_TIMEOUT_S = 2.0  # DME_BODY_TIMEOUT_S
PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype("<f4")
RAW = {"Content-Type": "application/octet-stream"}
JSON = {"Content-Type": "application/json"}
NPY = {"Content-Type": "application/x-npy"}
PLY = {"Content-Type": "model/ply"}
PCD = {"Content-Type": "application/x-pcd"}
TRIED: list[str] = []  # case ids, for the count in docs/reliability.md


@pytest.fixture(scope="module")
def server(artifacts: dict[str, Path]) -> Iterator[str]:
    env = {
        "DME_MODEL_LOADER": LINEAR_LOADER,
        "DME_MAX_BODY_BYTES": str(LIMIT),
        "DME_MAX_POINTS": str(MAX_POINTS),
        "DME_BODY_TIMEOUT_S": str(BODY_TIMEOUT_S),
    }
    with serve_in_subprocess(artifacts["a"], env, log_path=artifacts["root"] / "bad-input-server.log") as url:
        yield url


def npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=arr.dtype.kind == "O")
    return buf.getvalue()


class MakeMarker:
    """Unpickling this creates a file: proof that the server never unpickled the upload."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return (open, (self.path, "w"))


def json_body(doc: object) -> bytes:
    return json.dumps(doc, allow_nan=True).encode()


_ply_head = ply_bytes(PTS[:100], binary=True)
_pcd = pcd_bytes(PTS[:100], binary=True)
_npy = npy(PTS)
# fmt: off
CASES: list[tuple[str, str, bytes, dict[str, str], dict[str, object], int, str]] = [
    # (id, route, body, headers, query, status, words in the message)
    ("empty-raw", "part", b"", RAW, {"instruction": "pull"}, 400, "body is empty"),
    ("empty-json-points", "part", json_body({"points": [], "instruction": "pull"}), JSON, {}, 400, "N×3"),
    ("one-point-raw", "part", PTS[:1].tobytes(), RAW, {"instruction": "pull"}, 400, "same position"),
    ("one-point-json", "part", json_body({"points": [[0, 0, 0]], "instruction": "p"}), JSON, {}, 400, "same position"),
    ("one-point-scene", "scene", PTS[:1].tobytes(), RAW, {"instruction": "pull"}, 400, "same position"),
    ("nan-raw", "part", np.vstack([PTS, [[np.nan, 0, 0]]]).astype("<f4").tobytes(), RAW, {"instruction": "p"}, 400,
     "NaN or infinite"),
    ("inf-raw", "part", np.vstack([PTS, [[0, np.inf, 0]]]).astype("<f4").tobytes(), RAW, {"instruction": "p"}, 400,
     "NaN or infinite"),
    ("nan-json", "part", b'{"points": [[0, 0, NaN], [1, 1, 1]], "instruction": "pull"}', JSON, {}, 400, "NaN"),
    ("inf-json", "part", b'{"points": [[0, 0, -Infinity], [1, 1, 1]], "instruction": "pull"}', JSON, {}, 400, "NaN"),
    ("overflow-json", "part", b'{"points": [[0, 0, 1e300], [1, 1, 1]], "instruction": "pull"}', JSON, {}, 400,
     "infinite"),
    ("nan-scene", "scene", np.full((50, 3), np.nan, "<f4").tobytes(), RAW, {"instruction": "p"}, 400, "NaN"),
    ("raw-not-multiple-of-12", "part", PTS.tobytes()[:-5], RAW, {"instruction": "pull"}, 400, "multiple of 12"),
    ("json-n-by-2", "part", json_body({"points": [[1, 2], [3, 4]], "instruction": "p"}), JSON, {}, 400, "N×3"),
    ("json-n-by-4", "part", json_body({"points": [[1, 2, 3, 4]] * 3, "instruction": "p"}), JSON, {}, 400, "N×3"),
    ("json-ragged", "part", json_body({"points": [[1, 2, 3], [4, 5]], "instruction": "p"}), JSON, {}, 400, "N×3"),
    ("json-strings", "part", json_body({"points": [["a", "b", "c"]] * 2, "instruction": "p"}), JSON, {}, 400,
     "not numbers"),
    ("json-points-object", "part", json_body({"points": {"x": 1}, "instruction": "p"}), JSON, {}, 400, "N×3"),
    ("json-points-number", "part", json_body({"points": 3, "instruction": "p"}), JSON, {}, 400, "N×3"),
    ("json-array-body", "part", b"[1, 2, 3]", JSON, {}, 422, "JSON object"),
    ("json-malformed", "part", b'{"points": [[1,2,3]', JSON, {}, 400, "not valid JSON"),
    ("json-non-utf8", "part", b'{"points": [[1,2,3]], "instruction": "\xff\xfe"}', JSON, {}, 400, "not valid JSON"),
    ("npy-n-by-2", "part", npy(PTS[:, :2].copy()), NPY, {"instruction": "pull"}, 400, "N×3"),
    ("npy-3d", "part", npy(PTS.reshape(100, 3, 3)), NPY, {"instruction": "pull"}, 400, "N×3"),
    ("npy-strings", "part", npy(np.array([["a", "b", "c"]] * 4)), NPY, {"instruction": "pull"}, 400, "not numeric"),
    ("npy-complex", "part", npy(PTS.astype(np.complex64)), NPY, {"instruction": "pull"}, 400, "not numeric"),
    ("npy-truncated", "part", _npy[: len(_npy) // 2], NPY, {"instruction": "pull"}, 400, "truncated"),
    ("npy-bad-magic", "part", b"\x93NUMPY garbage", NPY, {"instruction": "pull"}, 400, "npy"),
    ("npy-header-only", "part", _npy[:60], NPY, {"instruction": "pull"}, 400, "npy"),
    ("ply-no-vertices", "part", b"ply\nformat ascii 1.0\nend_header\n", PLY, {"instruction": "pull"}, 400, "PLY"),
    ("ply-truncated", "part", _ply_head[: len(_ply_head) - 600], PLY, {"instruction": "pull"}, 400, "PLY"),
    ("ply-no-header-end", "part", b"ply\nformat ascii 1.0\nelement vertex 3\n", PLY, {"instruction": "p"}, 400, "PLY"),
    ("ply-bad-format", "part", b"ply\nformat weird 9.9\nelement vertex 1\nproperty float x\nend_header\n1\n", PLY,
     {"instruction": "pull"}, 400, "PLY"),
    ("ply-ascii-garbage", "part",
     b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
     b"1 2 x\n3 4 5\n", PLY, {"instruction": "pull"}, 400, "PLY"),
    ("ply-huge-count", "part",
     b"ply\nformat binary_little_endian 1.0\nelement vertex 999999999\nproperty float x\nproperty float y\n"
     b"property float z\nend_header\n" + b"\x00" * 24, PLY, {"instruction": "pull"}, 413, "limit"),
    ("not-a-ply", "part", b"hello world", PLY, {"instruction": "pull"}, 400, "PLY"),
    ("pcd-truncated", "part", _pcd[: len(_pcd) - 500], PCD, {"instruction": "pull"}, 400, "PCD"),
    ("pcd-no-fields", "part", b"# .PCD v0.7\nVERSION 0.7\nPOINTS 1\nDATA ascii\n1 2 3\n", PCD, {"instruction": "p"},
     400, "PCD"),
    ("pcd-bad-data", "part", _pcd.split(b"DATA")[0] + b"DATA lzf_weird\n", PCD, {"instruction": "pull"}, 400, "PCD"),
    ("xyz-text-garbage", "part", b"1 2 3\n4 five 6\n", {"Content-Type": "text/plain"}, {"instruction": "p"}, 400,
     "xyz"),
    ("body-just-over-limit", "part", b"\x00" * (LIMIT + 12), RAW, {"instruction": "pull"}, 413, "exceeds the limit"),
    ("too-many-points-raw", "part", np.zeros((MAX_POINTS + 1, 3), "<f4").tobytes(), RAW, {"instruction": "pull"},
     413, f"{MAX_POINTS:,}"),
    ("too-many-points-npy", "part", npy(np.zeros((MAX_POINTS + 1, 3), "<f4")), NPY, {"instruction": "pull"}, 413,
     f"{MAX_POINTS:,}"),
    ("too-many-points-scene", "scene", np.zeros((MAX_POINTS * 2, 3), "<f4").tobytes()[: LIMIT - LIMIT % 12], RAW,
     {"instruction": "pull"}, 413, f"{MAX_POINTS:,}"),
    ("instruction-missing", "part", PTS.tobytes(), RAW, {}, 422, "missing 'instruction'"),
    ("instruction-empty", "part", PTS.tobytes(), RAW, {"instruction": ""}, 422, "instruction is empty"),
    ("instruction-blank", "part", PTS.tobytes(), RAW, {"instruction": " \t "}, 422, "instruction is empty"),
    ("instruction-punctuation", "part", PTS.tobytes(), RAW, {"instruction": "?!."}, 422, "has no words"),
    ("instruction-huge", "part", json_body({"points": PTS.tolist(), "instruction": "pull " * 50_000}), JSON, {}, 422,
     "more than 1,000"),
    ("instruction-huge-query", "part", PTS.tobytes(), RAW, {"instruction": "pull " * 1000}, 422, "more than 1,000"),
    ("instruction-not-string", "part", json_body({"points": PTS.tolist(), "instruction": 7}), JSON, {}, 422,
     "expected a string"),
    ("steps-empty-list", "scene", json_body({"points": PTS.tolist(), "steps": [], "instruction": None}), JSON, {},
     422, "at least one step"),
    ("steps-blank", "scene", json_body({"points": PTS.tolist(), "steps": ["open the lid", ""]}), JSON, {}, 422,
     "steps[1]"),
    ("steps-not-strings", "scene", json_body({"points": PTS.tolist(), "steps": ["open", 3]}), JSON, {}, 422,
     "steps[1]: expected a string"),
    ("steps-no-words", "scene", PTS.tobytes(), RAW, {"step": ["open the lid", "!!"]}, 422, "steps[1]"),
    ("k-zero", "part", PTS.tobytes(), RAW, {"instruction": "pull", "k": 0}, 422, "outside 1..10"),
    ("k-negative", "part", PTS.tobytes(), RAW, {"instruction": "pull", "k": -3}, 422, "outside 1..10"),
    ("k-huge", "part", PTS.tobytes(), RAW, {"instruction": "pull", "k": 10**30}, 422, "top-k cap"),
    ("k-float", "part", json_body({"points": PTS.tolist(), "instruction": "p", "k": 2.5}), JSON, {}, 422,
     "not an integer"),
    ("k-text", "part", PTS.tobytes(), RAW, {"instruction": "pull", "k": "three"}, 422, "not an integer"),
    ("k-huge-scene", "scene", PTS.tobytes(), RAW, {"instruction": "pull", "k": 1000}, 422, "top-k cap"),
    ("frame-nan", "part", PTS.tobytes(), RAW, {"instruction": "p", "frame": ",".join(["nan"] * 16)}, 422, "NaN"),
    ("frame-not-rotation", "part", PTS.tobytes(), RAW,
     {"instruction": "p", "frame": "2,0,0,0,0,2,0,0,0,0,2,0,0,0,0,1"}, 422, "rotation"),
    ("origin-short", "scene", PTS.tobytes(), RAW, {"instruction": "p", "sensor_origin": "1,2"}, 422, "expected 3"),
    ("content-type-png", "part", PTS.tobytes(), {"Content-Type": "image/png"}, {"instruction": "p"}, 415,
     "is not supported"),
    ("content-type-missing", "part", PTS.tobytes(), {}, {"instruction": "p"}, 415, "Content-Type"),
    ("content-type-multipart", "part", PTS.tobytes(), {"Content-Type": "multipart/form-data; boundary=x"},
     {"instruction": "p"}, 415, "is not supported"),
    ("content-type-form", "part", b"points=1", {"Content-Type": "application/x-www-form-urlencoded"},
     {"instruction": "p"}, 415, "is not supported"),
    ("json-sent-as-text", "part", json_body({"points": PTS.tolist(), "instruction": "p"}),
     {"Content-Type": "text/plain"}, {"instruction": "p"}, 400, "xyz"),
    ("unknown-format", "part", PTS.tobytes(), RAW, {"instruction": "p", "format": "stl"}, 415, "format='stl'"),
    ("k-missing-with-steps-and-bad-origin", "scene", PTS.tobytes(), RAW, {"step": ["open"], "sensor_origin": "a,b,c"},
     422, "sensor_origin"),
]
# fmt: on


@pytest.mark.parametrize(
    ("route", "body", "headers", "params", "status", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_gets_the_documented_4xx(
    server: str, route: str, body: bytes, headers: dict[str, str], params: dict[str, object], status: int, needle: str
) -> None:
    path = "/v1/infer/part" if route == "part" else "/v1/infer"
    resp = httpx.post(server + path, content=body, headers=headers, params=params, timeout=60)  # type: ignore[arg-type]
    got, detail = resp.status_code, resp.json()["detail"]
    TRIED.append(route)
    assert got == status, detail
    assert needle.lower() in detail.lower(), detail
    assert httpx.get(server + "/healthz", timeout=5).status_code == 200


def test_a_pickled_npy_is_refused_and_never_unpickled(server: str, tmp_path: Path) -> None:
    marker = tmp_path / "unpickled-marker"
    evil = np.empty(2, dtype=object)
    evil[0] = MakeMarker(str(marker))
    evil[1] = MakeMarker(str(marker))
    body = npy(evil)
    assert pickle.dumps(MakeMarker(str(marker)))  # the payload really is a pickle that would create the file
    pickle.loads(pickle.dumps(MakeMarker(str(tmp_path / "control"))))
    assert (tmp_path / "control").exists()  # control: unpickling it does create the file
    for route in ("/v1/infer/part", "/v1/infer"):
        r = httpx.post(server + route, content=body, headers=NPY, params={"instruction": "pull"}, timeout=30)
        assert r.status_code == 400, r.text
        assert "pickled" in r.json()["detail"] and "refused" in r.json()["detail"]
    time.sleep(0.2)
    assert not marker.exists()


def raw_request(
    url: str, method: str, target: str, headers: dict[str, str], body: bytes, timeout: float = 10.0
) -> dict[str, object]:
    """Send a request over a plain socket (headers exactly as given); return status, detail and seconds taken."""
    u = urlsplit(url)
    t0 = time.monotonic()
    with socket.create_connection((u.hostname, u.port), timeout=timeout) as s:
        head = f"{method} {target} HTTP/1.1\r\nHost: {u.hostname}\r\nConnection: close\r\n"
        head += "".join(f"{k}: {v}\r\n" for k, v in headers.items())
        if not any(k.lower() == "content-length" for k in headers):
            head += f"Content-Length: {len(body)}\r\n"
        s.sendall(head.encode() + b"\r\n" + body)
        status, data = read_response(s)
    return {"status": status, "detail": json.loads(data)["detail"], "seconds": time.monotonic() - t0}


def read_response(s: socket.socket) -> tuple[int, bytes]:
    buf = b""
    while b"\r\n\r\n" not in buf:
        chunk = s.recv(65536)
        if not chunk:
            break
        buf += chunk
    head, _, rest = buf.partition(b"\r\n\r\n")
    status = int(head.split(b" ", 2)[1])
    length = next(
        (int(ln.split(b":", 1)[1]) for ln in head.split(b"\r\n") if ln.lower().startswith(b"content-length:")), None
    )
    while length is not None and len(rest) < length:
        chunk = s.recv(65536)
        if not chunk:
            break
        rest += chunk
    return status, rest[:length] if length is not None else rest


def test_far_oversized_content_length_is_refused_at_once(server: str) -> None:
    """Content-Length of 10 GB but only a few bytes sent: 413 comes back promptly, the server never waits for
    (or allocates) the body."""
    for path in ("/v1/infer/part?instruction=pull", "/v1/infer?instruction=pull"):
        r = raw_request(server, "POST", path, {**RAW, "Content-Length": str(10 * 1024**3)}, b"\x00" * 12, timeout=5)
        assert r["status"] == 413, r
        assert "exceeds the limit" in str(r["detail"]) and f"{LIMIT:,}" in str(r["detail"])
        assert float(r["seconds"]) < 2.0  # type: ignore[arg-type]


def test_a_trickled_body_times_out_while_others_are_served(server: str) -> None:
    """A client sending its body one byte at a time gets 408 after DME_BODY_TIMEOUT_S; meanwhile the service
    answers healthy requests at normal speed."""
    u = urlsplit(server)
    body = PTS.tobytes()
    result: dict[str, object] = {}

    def slow_client() -> None:
        t0 = time.monotonic()
        with socket.create_connection((u.hostname, u.port), timeout=30) as s:
            head = (
                f"POST /v1/infer/part?instruction=pull HTTP/1.1\r\nHost: x\r\nContent-Type: application/octet-stream"
                f"\r\nContent-Length: {len(body)}\r\nConnection: close\r\n\r\n"
            )
            s.sendall(head.encode())
            s.setblocking(False)
            sent = 0
            status_data: tuple[int, bytes] | None = None
            while sent < len(body) and time.monotonic() - t0 < 20:
                try:
                    s.send(body[sent : sent + 1])
                    sent += 1
                except (BlockingIOError, BrokenPipeError, ConnectionResetError):
                    break
                try:
                    if s.recv(1, socket.MSG_PEEK):
                        break  # the server answered before the body was complete
                except BlockingIOError:
                    pass
                time.sleep(0.05)
            s.setblocking(True)
            s.settimeout(10)
            status_data = read_response(s)
        result.update(status=status_data[0], detail=json.loads(status_data[1])["detail"], bytes_sent=sent)
        result["seconds"] = time.monotonic() - t0

    t = threading.Thread(target=slow_client)
    t.start()
    healthy = []
    while t.is_alive():
        t0 = time.monotonic()
        r = httpx.post(server + "/v1/infer/part", content=body, headers=RAW, params={"instruction": "pull"}, timeout=10)
        healthy.append((r.status_code, time.monotonic() - t0))
        time.sleep(0.05)
    t.join()
    assert result["status"] == 408, result
    assert "DME_BODY_TIMEOUT_S" in str(result["detail"])
    assert BODY_TIMEOUT_S - 0.2 < float(result["seconds"]) < BODY_TIMEOUT_S + 3  # type: ignore[arg-type]
    assert int(result["bytes_sent"]) < len(body)  # type: ignore[call-overload]
    assert len(healthy) >= 5 and all(code == 200 for code, _ in healthy), healthy
    assert max(sec for _, sec in healthy) < 1.5, healthy


def test_clients_stalled_in_their_headers_do_not_block_others(server: str) -> None:
    """50 connections that send half a request line and stall (slowloris) hold no worker: a healthy request on
    a fresh connection is answered at normal speed meanwhile. (uvicorn has no header timeout: these sockets stay
    open until the client goes; see docs/reliability.md.)"""
    u = urlsplit(server)
    stalled = []
    try:
        for _ in range(50):
            s = socket.create_connection((u.hostname, u.port), timeout=5)
            s.sendall(b"POST /v1/infer/part?instruction=pu")
            stalled.append(s)
        t0 = time.monotonic()
        r = httpx.post(server + "/v1/infer/part", content=PTS.tobytes(), headers=RAW, params={"instruction": "pull"})
        assert r.status_code == 200 and time.monotonic() - t0 < 2.0
    finally:
        for s in stalled:
            s.close()


def test_count_of_bad_inputs_tried() -> None:
    """Runs last in this module: the number of bad-input cases sent (reported in docs/reliability.md)."""
    n = len(TRIED) + 1 + 2 + 1 + 1  # + pickle, 10-GB Content-Length (two routes), trickle, stalled headers
    print(f"bad inputs tried: {n} ({len(CASES)} matrix cases)")
    assert len(TRIED) <= len(CASES)
