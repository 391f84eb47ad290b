"""The user-library format: the hand-written fixture loads as a dataset; broken directories are refused with
errors that name the file, the line and the field (docs/library-format.md).

    pytest tests/data/test_user_library_format.py
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from dme.data import load_dataset
from dme.data.user_library import LibraryFormatError, load_user_library, schema

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
LIB = FIXTURES / "user_library"
BROKEN = FIXTURES / "user_library_broken"


def test_fixture_loads_as_a_dataset() -> None:
    ds = load_dataset("user-library", path=str(LIB))
    assert ds.name == "user-library:test-kitchen"
    assert [d.demo_id for d in ds.demos] == ["drawer-pull-1", "drawer-pull-2", "knob-turn-1", "pantry-open-1"]
    assert not any(d.expert for d in ds.demos)
    # one pair per instruction, the demo on its first instruction's pair; the two drawer demos share one part
    assert [p.instruction.text for p in ds.pairs][:3] == [
        "pull the drawer open",
        "open the top drawer",
        "slide the drawer out",
    ]
    assert ds.pairs[0].part is ds.pairs[2].part and ds.pairs[0].part_name == "handle"
    assert [d.pair_id for d in ds.demos] == [0, 2, 3, 5]
    assert ds.folds == {"kitchen_drawer": 1, "stove": 1, "pantry": 1}
    assert ds.extras["warnings"] == []
    # the PLY and npy parts are read as written
    ply = ds.pairs[0].part.points
    assert ply.shape == (200, 3) and np.all(np.abs(ply[:, 0]) <= 0.06 + 1e-6)
    assert np.array_equal(ds.pairs[3].part.points, np.load(LIB / "parts/knob.npy"))
    gripper = ds.demos[0].trajectory.gripper.tolist()
    assert gripper == [0, 0, 1, 2, 2, 0]


def test_scene_part_and_scene_frame_trajectory_are_mapped_into_the_part_frame() -> None:
    ds = load_user_library(LIB)
    pantry = ds.pairs[5].part
    scene_lines = (LIB / "scenes/pantry.ply").read_text().split("end_header\n", 1)[1].split("\n")
    scene = np.array([[float(v) for v in line.split()] for line in scene_lines if line.strip()])
    idx = np.load(LIB / "masks/pantry_handle.npy")
    T = pantry.frame
    assert np.allclose(T[:3, 3], [0.2, 1.0, 0.8])
    back = pantry.points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]  # part → scene
    assert np.allclose(back, scene[idx], atol=1e-5)
    traj = ds.demos[3].trajectory
    # the grasp at (0.2, 0.955, 0.8) in the scene is 4.5 cm out of the door along the part's z
    assert np.allclose(traj.positions[1], [0.0, 0.0, 0.045], atol=1e-6)
    assert np.allclose(np.linalg.norm(traj.orientations, axis=1), 1.0)


def errors_of(root: Path) -> list[str]:
    with pytest.raises(LibraryFormatError) as info:
        load_user_library(root)
    return info.value.errors


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("missing_field", "demos.jsonl line 2: instructions: required field missing"),
        (
            "bad_gripper",
            "demos.jsonl line 3: trajectory.waypoints[2].gripper: 'shut' is not one of ['open', 'closed', 'holding']",
        ),
        ("missing_part", "demos.jsonl line 2: part.file: file parts/handle.ply does not exist"),
    ],
)
def test_broken_directories_name_file_line_and_field(name: str, expected: str) -> None:
    errs = errors_of(BROKEN / name)
    assert errs == [expected]
    with pytest.raises(LibraryFormatError, match="1 problem"):
        load_user_library(BROKEN / name)


def copy_lib(tmp_path: Path) -> Path:
    root = tmp_path / "lib"
    shutil.copytree(LIB, root)
    return root


def rewrite_line(root: Path, line: int, edit) -> None:  # type: ignore[no-untyped-def]
    path = root / "demos.jsonl"
    lines = path.read_text().splitlines()
    doc = json.loads(lines[line - 1])
    edit(doc)
    lines[line - 1] = json.dumps(doc)
    path.write_text("\n".join(lines) + "\n")


def test_semantic_checks_are_all_reported_at_once(tmp_path: Path) -> None:
    root = copy_lib(tmp_path)

    def bad_quaternion(d: dict) -> None:
        d["trajectory"]["waypoints"][1]["orientation"] = [0.5, 0.0, 0.0, 0.5]

    def nan_position(d: dict) -> None:
        d["trajectory"]["waypoints"][0]["position"] = [float("nan"), 0.0, 0.1]

    def duplicate_id(d: dict) -> None:
        d["id"] = "drawer-pull-1"

    def few_points(d: dict) -> None:
        d["part"]["indices"] = list(range(900, 910))

    rewrite_line(root, 1, bad_quaternion)
    rewrite_line(root, 2, duplicate_id)
    rewrite_line(root, 3, nan_position)
    rewrite_line(root, 4, few_points)
    errs = errors_of(root)
    assert errs == [
        "demos.jsonl line 1: trajectory.waypoints[1].orientation: quaternion norm 0.707107 is not 1 "
        "(a unit quaternion in xyzw order; normalise it)",
        "demos.jsonl line 2: id: 'drawer-pull-1' is already the id of demos.jsonl line 1",
        "demos.jsonl line 3: trajectory.waypoints[0].position: contains NaN or infinite values",
        "demos.jsonl line 4: part.indices: 10 points; a part needs at least 50 (defaults.min_part_points)",
    ], errs


def test_header_and_part_errors(tmp_path: Path) -> None:
    root = copy_lib(tmp_path)
    (root / "library.json").write_text(json.dumps({"format": "dme-library", "version": 2, "units": "mm"}))
    errs = errors_of(root)
    assert errs[0].startswith("library.json: units: 'mm' is not one of ['m']"), errs
    assert any(e.startswith("library.json: version: 1 was expected") for e in errs), errs

    root = copy_lib(tmp_path / "b")

    def both_forms(d: dict) -> None:
        d["part"]["scene"] = "scenes/pantry.ply"

    def escape(d: dict) -> None:
        d["part"]["file"] = "../../etc/passwd.ply"

    def scene_frame_without_frame(d: dict) -> None:
        d["trajectory"]["frame"] = "scene"

    rewrite_line(root, 1, both_forms)
    rewrite_line(root, 2, escape)
    rewrite_line(root, 3, scene_frame_without_frame)
    errs = errors_of(root)
    assert errs[0].startswith("demos.jsonl line 1: part: give either 'file'"), errs
    assert errs[1] == (
        "demos.jsonl line 2: part.file: '../../etc/passwd.ply' points outside the library directory; "
        "use a path relative to it"
    ), errs
    assert errs[2] == (
        "demos.jsonl line 3: trajectory.frame: 'scene' needs part.frame (T_scene_part) to map the waypoints"
    ), errs


def test_conflicting_part_names_and_bad_json(tmp_path: Path) -> None:
    root = copy_lib(tmp_path)

    def other_cloud_same_name(d: dict) -> None:
        d["object_id"] = "kitchen_drawer"
        d["part"]["name"] = "handle"

    rewrite_line(root, 3, other_cloud_same_name)
    with (root / "demos.jsonl").open("a") as f:
        f.write('{"id": "broken", \n')
    errs = errors_of(root)
    assert errs[0].startswith("demos.jsonl line 5: not valid JSON"), errs
    assert errs[1].startswith("demos.jsonl line 3: part.name: 'handle' of object 'kitchen_drawer' is already"), errs


def test_demos_json_list_and_warnings(tmp_path: Path) -> None:
    root = copy_lib(tmp_path)
    docs = [json.loads(line) for line in (root / "demos.jsonl").read_text().splitlines()]
    (root / "demos.jsonl").unlink()
    docs[2]["trajectory"]["waypoints"][0]["position"] = [0.0, 0.0, 1.5]  # 1.5 m above a knob: warned, not refused
    (root / "demos.json").write_text(json.dumps(docs))
    header = json.loads((root / "library.json").read_text())
    del header["demos"]
    (root / "library.json").write_text(json.dumps(header))
    ds = load_user_library(root)
    assert len(ds.demos) == 4 and ds.extras["demos_file"] == "demos.json"
    assert len(ds.extras["warnings"]) == 1 and ds.extras["warnings"][0].startswith("demos.json item 3: a waypoint")
    docs[0]["trajectory"]["waypoints"] = docs[0]["trajectory"]["waypoints"][:1]
    (root / "demos.json").write_text(json.dumps(docs))
    assert errors_of(root)[0].startswith("demos.json item 1: trajectory.waypoints: [{")


def test_shipped_schemas_are_valid_draft_2020_12() -> None:
    from jsonschema import Draft202012Validator

    for name in ("library", "demo"):
        Draft202012Validator.check_schema(schema(name))
    assert schema("demo")["$defs"]["waypoint"]["properties"]["gripper"]["enum"] == ["open", "closed", "holding"]
