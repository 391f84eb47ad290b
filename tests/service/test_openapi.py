"""The contract says what it means: every route of ``/openapi.json`` has an example for each input it takes,
the examples are accepted by the running server (200), and the body schemas require what the server requires.

    pytest tests/service/test_openapi.py
"""

from __future__ import annotations

from typing import Any

import httpx
import pytest

ADMIN_KEY = "admin-secret-123"  # the session server of tests/service/conftest.py


@pytest.fixture(scope="module")
def spec(server: str) -> dict[str, Any]:
    r = httpx.get(server + "/openapi.json", timeout=30)
    assert r.status_code == 200
    return r.json()


def operations(spec: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    return [(m.upper(), path, op) for path, item in spec["paths"].items() for m, op in item.items()]


def example_request(server: str, method: str, path: str, op: dict[str, Any]) -> httpx.Request:
    for p in op.get("parameters", []):
        if p["in"] == "path":
            path = path.replace("{" + p["name"] + "}", str(p["example"]))
    headers = {"X-API-Key": ADMIN_KEY} if op["operationId"].startswith("admin_") else {}
    body = op.get("requestBody", {}).get("content", {}).get("application/json")
    if body is None:
        return httpx.Request(method, server + path, headers=headers)
    ex = next(iter(body["examples"].values()))
    if "externalValue" in ex:
        content = httpx.get(server + ex["externalValue"]).content
        headers["Content-Type"] = "application/json"
        return httpx.Request(method, server + path, headers=headers, content=content)
    return httpx.Request(method, server + path, headers=headers, json=ex["value"])


def test_every_route_has_an_example_for_each_input(spec: dict[str, Any]) -> None:
    ops = operations(spec)
    assert {op["operationId"] for _, _, op in ops} >= {
        "infer_part", "infer_scene", "get_trajectory", "get_index", "healthz", "readyz", "metrics", "admin_reload",
        "get_example",
    }  # fmt: skip
    for method, path, op in ops:
        for p in op.get("parameters", []):
            if p["in"] == "path" or p.get("required"):
                assert "example" in p, (method, path, p["name"])
        if "requestBody" in op:
            body = op["requestBody"]["content"].get("application/json")
            assert body is not None and body.get("examples"), (method, path)
            for ex in body["examples"].values():
                assert "value" in ex or ex.get("externalValue", "").startswith("/"), (method, path, ex)


def test_the_examples_are_accepted(server: str, spec: dict[str, Any]) -> None:
    with httpx.Client(timeout=120) as c:
        for method, path, op in operations(spec):
            r = c.send(example_request(server, method, path, op))
            assert r.status_code == 200, (method, path, r.status_code, r.text[:300])


def test_body_schemas_require_what_the_server_requires(server: str, spec: dict[str, Any]) -> None:
    part = spec["paths"]["/v1/infer/part"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    assert set(part["required"]) == {"points", "instruction"}
    scene = spec["paths"]["/v1/infer"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    assert scene["required"] == ["points"] and {"instruction", "steps"} == {r["required"][0] for r in scene["anyOf"]}
    pts = [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]]
    for path in ("/v1/infer/part", "/v1/infer"):  # what the schema forbids, the server refuses
        r = httpx.post(server + path, json={"points": pts}, timeout=30)
        assert r.status_code == 422 and "instruction" in r.json()["detail"], r.text
    unknown = httpx.get(server + "/v1/examples/nope")
    assert unknown.status_code == 404 and "infer_scene" in unknown.json()["detail"]
