"""The client's result dataclasses (``dme_client.models``) against the service's OpenAPI document: the client is
its own distribution, so it keeps its own models instead of importing the service's schemas, and this test is
what keeps the two from drifting apart. For each pair: every client field is a property of the schema (the client
invents nothing), every required property is parsed by the client (or listed here as deliberately derived), and a
client field without a default is required by the schema (a response can never lack it).

    pytest tests/clients/test_models_openapi.py
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from dme_client import models

from service.config import Settings
from service.main import create_app

# client dataclass -> (OpenAPI schema, client field -> schema property where the names differ, required properties
# the client derives instead of storing)
PAIRS: dict[type, tuple[str, dict[str, str], set[str]]] = {
    models.Waypoints: (
        "WaypointOut",
        {"positions": "position", "orientations": "orientation"},  # one array per field, one item per waypoint
        set(),
    ),
    models.Source: ("SourceOut", {}, set()),
    models.Fit: ("FitOut", {}, set()),
    models.GraspFit: ("GraspFitOut", {}, set()),
    models.TrajectoryHit: ("TrajectoryHit", {}, set()),
    models.Confidence: ("Confidence", {}, set()),
    models.Segment: ("SegmentOut", {}, {"n_points"}),  # len(point_indices)
    models.PartResult: ("PartInferenceOut", {}, set()),
    models.StepResult: ("StepOut", {}, set()),
    models.SceneResult: ("SceneInferenceOut", {"frame_convention": "frame"}, set()),  # frame.convention
    models.LibraryTrajectory: ("LibraryTrajectoryOut", {}, set()),
    models.IndexInfo: ("IndexOut", {}, set()),
    models.ReloadResult: ("ReloadOut", {}, set()),
}


@pytest.fixture(scope="module")
def schemas() -> dict[str, dict[str, Any]]:
    doc = create_app(Settings(artifact="/nonexistent")).openapi()  # the document only: nothing is loaded
    return doc["components"]["schemas"]


@pytest.mark.parametrize("cls", list(PAIRS), ids=lambda c: c.__name__)
def test_client_model_matches_the_service_schema(cls: type, schemas: dict[str, dict[str, Any]]) -> None:
    name, renames, derived = PAIRS[cls]
    schema = schemas[name]
    props, required = set(schema["properties"]), set(schema.get("required", ()))
    fields = {f.name: f for f in dataclasses.fields(cls)}
    as_property = {renames.get(n, n): f for n, f in fields.items()}
    assert set(as_property) <= props, f"{cls.__name__}: fields not in {name}: {sorted(set(as_property) - props)}"
    missing = required - set(as_property) - derived
    assert not missing, f"{cls.__name__} does not parse {name}'s required {sorted(missing)}"
    no_default = {
        p
        for p, f in as_property.items()
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    assert no_default <= required, f"{cls.__name__}: {sorted(no_default - required)} may be absent from {name}"


def test_every_response_schema_of_the_client_routes_is_paired(schemas: dict[str, dict[str, Any]]) -> None:
    paired = {name for name, _, _ in PAIRS.values()}
    # the schemas a client result is parsed from; the others are the service's own (health, errors, requests) or
    # nested ones the client reads without a model of its own (the runner-up candidates, the frame description)
    own = {"ErrorOut", "HTTPValidationError", "ValidationError", "HealthOut", "ReadyOut", "ReloadIn"}
    unmodelled = {"CandidateOut", "FrameOut"}
    assert set(schemas) - own - unmodelled == paired
