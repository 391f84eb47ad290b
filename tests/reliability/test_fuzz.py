"""Schema fuzzing: schemathesis drives the in-process app from its own OpenAPI schema (JSON and binary bodies).

Every generated request — fitting the schema (positive) or not (negative) — must get a non-5xx answer whose
status, content type, headers and body match the schema (all of schemathesis' checks, with the admin key sent).

    pytest tests/reliability/test_fuzz.py -s                     # prints the number of cases per operation
    DME_FUZZ_EXAMPLES=500 pytest tests/reliability/test_fuzz.py  # more examples per operation and mode
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import schemathesis
from checks import ADMIN_KEY
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.config import SchemathesisConfig

from index_builder.testing import LINEAR_LOADER
from service.config import Settings
from service.main import create_app
from service.payloads import CONTENT_TYPES

EXAMPLES = int(os.environ.get("DME_FUZZ_EXAMPLES", "60"))
BINARY_EXAMPLES = max(1, EXAMPLES // 4)  # per binary content type and route
OPERATIONS = [
    ("GET", "/healthz"),
    ("GET", "/readyz"),
    ("GET", "/metrics"),
    ("GET", "/v1/index"),
    ("GET", "/v1/trajectories/{trajectory_id}"),
    ("POST", "/v1/infer/part"),
    ("POST", "/v1/infer"),
    ("POST", "/v1/admin/reload"),
    ("GET", "/v1/examples/{name}"),
]


# schemathesis knows how to send only some binary types; the others are raw bytes too
@schemathesis.serializer(*CONTENT_TYPES)
def _raw_bytes(_ctx: object, value: object) -> dict[str, bytes]:
    return {"data": value if isinstance(value, bytes) else str(value).encode()}


SETTINGS = settings(deadline=None, suppress_health_check=list(HealthCheck), derandomize=True, database=None)
# negative cases too (the example names are any string: nothing is schema-invalid there)
WITH_INPUTS = {"/v1/trajectories/{trajectory_id}", "/v1/infer/part", "/v1/infer", "/v1/admin/reload"}
CASES: dict[str, int] = {}
# each binary format's header start, so random tails reach the parsers' header and body code
MAGIC = {
    "raw": b"",
    "npy": b"\x93NUMPY\x01\x00",
    "ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n",
    "pcd": b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n",
    "xyz": b"0.1 0.2 0.3\n",
}
MEDIA: dict[str, int] = {}  # request bodies by content type
# Schema-valid clouds can still be unusable (all points equal, k above the server's cap, an instruction without
# words): the documented 4xx answers are accepted for positive data; anything else (415, 5xx, ...) still fails.
CONFIG = SchemathesisConfig.from_dict(
    {"checks": {"positive_data_acceptance": {"expected-statuses": ["2xx", 400, 401, 403, 404, 413, 422]}}}
)


@pytest.fixture()
def api_schema(artifacts: dict[str, Path]) -> schemathesis.BaseSchema:
    app = create_app(
        Settings(
            artifact=str(artifacts["a"]),
            admin_api_key=ADMIN_KEY,
            model_loader=LINEAR_LOADER,
            max_body_bytes=256 * 1024,
            max_points=5000,
            batch_max_delay_ms=0.0,
        )
    )
    # a fresh app per test: schemathesis ends the ASGI lifespan after each test
    return schemathesis.openapi.from_asgi("/openapi.json", app, config=CONFIG)


def test_every_operation_is_fuzzed(api_schema: schemathesis.BaseSchema) -> None:
    ops = {(r.ok().method.upper(), r.ok().path) for r in api_schema.get_all_operations()}
    assert ops == set(OPERATIONS)


@pytest.mark.parametrize(
    ("method", "path", "mode"),
    [(m, p, g) for m, p in OPERATIONS for g in GenerationMode if g is GenerationMode.POSITIVE or p in WITH_INPUTS],
)
def test_no_5xx_and_responses_match_the_schema(
    api_schema: schemathesis.BaseSchema, method: str, path: str, mode: GenerationMode
) -> None:
    op = api_schema[path][method]
    key = f"{method} {path} {mode.value}"
    CASES[key] = 0

    @given(case=op.as_strategy(generation_mode=mode))
    @settings(SETTINGS, max_examples=EXAMPLES)
    def run(case: schemathesis.Case) -> None:
        CASES[key] += 1
        MEDIA[case.media_type or "-"] = MEDIA.get(case.media_type or "-", 0) + 1
        case.call_and_validate(headers={"X-API-Key": ADMIN_KEY})

    run()
    print(f"fuzzed {key}: {CASES[key]} cases (total so far {sum(CASES.values())}; bodies by type {MEDIA})")


@pytest.mark.parametrize("path", ["/v1/infer/part", "/v1/infer"])
def test_binary_bodies_of_every_content_type(api_schema: schemathesis.BaseSchema, path: str) -> None:
    """Random bytes under each binary content type (raw, npy, PLY, PCD, XYZ), query parameters fuzzed too."""
    op = api_schema[path]["POST"]
    for ct, fmt in CONTENT_TYPES.items():
        key = f"POST {path} {ct}"
        CASES[key] = 0

        @given(data=st.data())
        @settings(SETTINGS, max_examples=BINARY_EXAMPLES)
        def run(data: st.DataObject) -> None:
            body = data.draw(st.binary(max_size=2048).map(lambda b: MAGIC[fmt] + b) | st.binary(max_size=512))  # noqa: B023
            case = data.draw(op.as_strategy(body=body, media_type=ct))  # noqa: B023
            CASES[key] += 1  # noqa: B023
            case.call_and_validate(headers={"X-API-Key": ADMIN_KEY})

        run()
    n = sum(v for k, v in CASES.items() if k.startswith(f"POST {path} ") and "/" in k.split()[-1])
    print(f"fuzzed {path} binary: {n} cases over {len(CONTENT_TYPES)} content types (total {sum(CASES.values())})")
    assert n >= len(CONTENT_TYPES) * min(BINARY_EXAMPLES, 5)
