"""Tests of the original-layout loader on the tiny fixture: ``pytest tests/data/test_robobarista_layout.py``.

The fixture (tests/fixtures/robobarista_layout, written by tests/fixtures/make_robobarista_layout.py) has
3 objects in folds 1..3, 6 pairs, 4 manuals, 13 crowd trajectory files and 1 expert file.
"""

from __future__ import annotations

import ast
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from dme.data import DataError, load_dataset
from dme.data.robobarista_layout import load_robobarista_layout, parse_trajectory_file, read_point_cloud

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "robobarista_layout"


@pytest.fixture(scope="module")
def ds():
    return load_robobarista_layout(FIXTURE)


@pytest.fixture
def copy(tmp_path: Path) -> Path:
    root = tmp_path / "dataset"
    shutil.copytree(FIXTURE, root)
    return root


def _reference_parse(path: Path) -> tuple[list[int], list[list[float]]]:
    """Slow obvious reading of a trajectory file: the last action before each waypoint gives its state."""
    codes = {"open": 0, "close": 1, "hold": 2}
    state, grip, wps = None, [], []
    for line in path.read_text().splitlines():
        item = ast.literal_eval(line)
        if isinstance(item, str):
            state = codes[item.split()[0]]
        else:
            grip.append(state)
            wps.append(item)
    return grip, wps


def test_counts_and_folds(ds) -> None:
    assert ds.name == "robobarista"
    assert ds.summary() == {"name": "robobarista", "objects": 3, "pairs": 6, "crowd_demos": 13, "expert_demos": 1,
                            "manuals": 4, "scenes": 0}  # fmt: skip
    assert ds.folds == {"obj001": 1, "obj002": 2, "obj003": 3}
    assert ds.extras["ambiguous_demos"] == []


def test_pairs_in_manual_order_with_their_clouds(ds) -> None:
    got = [(p.pair_id, p.object_id, p.part_name, p.instruction.text) for p in ds.pairs]
    assert got == [
        (0, "obj001", "part_1", "Push the power button."),
        (1, "obj001", "part_2", "Turn the knob right."),
        (2, "obj002", "part_1", "Push the button."),
        (3, "obj002", "part_2", "Pull the lever down."),
        (4, "obj002", "part_1", "Hold the cup below the nozzle."),
        (5, "obj003", "part_1", "Hold the mug under the spout until it is full."),
    ]
    assert ds.pairs[4].instruction.tokens == ("hold", "the", "cup", "below", "the", "nozzle")
    for p in ds.pairs:
        raw = np.loadtxt(FIXTURE / p.object_id / f"pointcloud_{p.object_id}_{p.part_name}", delimiter=",")
        assert p.grid is None and p.part is not None and p.part.name == p.part_name
        np.testing.assert_allclose(p.part.points, raw[:, :3], atol=1e-7)
        np.testing.assert_allclose(p.part.colors, raw[:, 3:] / 255.0, atol=1e-7)
        np.testing.assert_array_equal(p.part.frame, np.eye(4))
    assert ds.pairs[2].part is ds.pairs[4].part  # one cloud per part, shared by its pairs


def test_manuals(ds) -> None:
    assert [(m.manual_id, m.object_id, m.steps) for m in ds.manuals] == [
        ("obj001/manual_1", "obj001", (0, 1)),
        ("obj002/manual_1", "obj002", (2,)),
        ("obj002/manual_2", "obj002", (3, 4)),
        ("obj003/manual_1", "obj003", (5,)),
    ]


def test_demos_link_files_to_pairs(ds) -> None:
    pair_of = {d.demo_id: d.pair_id for d in ds.demos if not d.expert}
    assert pair_of == {
        # obj001: the entry's uuid is the file name
        "aaaa0001-0000-0000-0000-000000000001_1": 0,
        "aaaa0001-0000-0000-0000-000000000001_2": 1,
        "bbbb0001-0000-0000-0000-000000000001_1": 0,
        "bbbb0001-0000-0000-0000-000000000001_2": 1,
        # obj002: uuid + _<step>; part_1 has two pairs, the suffix (manual step) picks one
        "cccc0002-0000-0000-0000-000000000002_1": 2,
        "cccc0002-0000-0000-0000-000000000002_2": 4,
        "dddd0002-0000-0000-0000-000000000002_1": 3,
        "dddd0002-0000-0000-0000-000000000002_3": 3,
        "eeee0002-0000-0000-0000-000000000002_1": 2,
        "eeee0002-0000-0000-0000-000000000002_2": 4,
        "ffff0003-0000-0000-0000-000000000003_1": 5,
        "ffff0003-0000-0000-0000-000000000004_1": 5,
        "ffff0003-0000-0000-0000-000000000005_1": 5,
    }
    assert ds.expert_of == {5: 13} and ds.demos[13].demo_id == "obj003/expert/part_1"
    assert ds.crowd_demos_of[5] == [10, 11, 12]


def test_trajectories_match_a_slow_reading(ds) -> None:
    for d in ds.demos:
        obj = ds.pair_by_id[d.pair_id].object_id
        path = FIXTURE / obj / ("expert/part_1" if d.expert else f"user_input/{d.demo_id}")
        grip, wps = _reference_parse(path)
        assert list(d.trajectory.gripper) == grip
        np.testing.assert_allclose(d.trajectory.positions, [w[:3] for w in wps], rtol=0, atol=1e-15)
        np.testing.assert_allclose(d.trajectory.orientations, [w[3:] for w in wps], atol=1e-11)
    assert ds.extras["end_action"]["ffff0003-0000-0000-0000-000000000004_1"] == "open"
    assert sum(v is not None for v in ds.extras["end_action"].values()) == 1


def test_load_dataset_by_name() -> None:
    assert load_dataset("robobarista", str(FIXTURE)).content_hash == load_robobarista_layout(FIXTURE).content_hash
    with pytest.raises(DataError, match="needs --data-path"):
        load_dataset("robobarista")


def test_fixture_script_is_reproducible(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_fixture", FIXTURE.parent / "make_robobarista_layout.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(mod, "ROOT", tmp_path / "out")
    mod.RNG = np.random.default_rng(7)
    mod.main()
    written = sorted(p.relative_to(tmp_path / "out") for p in (tmp_path / "out").rglob("*") if p.is_file())
    assert written == sorted(p.relative_to(FIXTURE) for p in FIXTURE.rglob("*") if p.is_file())
    for rel in written:
        assert (tmp_path / "out" / rel).read_bytes() == (FIXTURE / rel).read_bytes(), rel


# ---- malformed input ------------------------------------------------------------------------------------

TRAJ = "obj001/user_input/aaaa0001-0000-0000-0000-000000000001_1"


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("__import__('os').system('true')", r":3: not a quoted action or a list literal"),
        ('"grab"', r":3: unknown gripper action 'grab'"),
        ('"open wide"', r":3: action 'open wide' takes no options"),
        ("[1, 2, 3]", r":3: a waypoint must be a list"),
        ("[0, 0, 0, 0, 0, 0, 'x']", r":3: waypoint values must be numbers"),
        ("[0, 0, 0, 0, 0, 0, 2]", r":3: waypoint\[1\]\.orientation: quaternion norm 2 is not 1"),
        ("[0, 0, nan, 0, 0, 0, 1]", r":3: not a quoted action"),  # nan is a name, not a literal
        ("[0, 0, 1e999, 0, 0, 0, 1]", r":3: waypoint\[1\]\.position: contains NaN or infinite"),
    ],
)
def test_malformed_trajectory_line(copy: Path, line: str, message: str) -> None:
    path = copy / TRAJ
    lines = path.read_text().splitlines()
    lines[2] = line
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=re.escape(str(path)) + message):
        load_robobarista_layout(copy)


def test_waypoint_before_any_action(tmp_path: Path) -> None:
    path = tmp_path / "t"
    path.write_text('[0, 0, 0, 0, 0, 0, 1]\n"open"\n[0, 0, 0, 0, 0, 0, 1]\n')
    with pytest.raises(DataError, match=r"t:1: waypoint before any gripper action"):
        parse_trajectory_file(path)
    path.write_text('"open"\n\n')
    with pytest.raises(DataError, match="has no waypoints"):
        parse_trajectory_file(path)


def test_hold_with_options_and_close_alias(tmp_path: Path) -> None:
    path = tmp_path / "t"
    path.write_text('"hold 0.1 0.2"\n[0, 0, 0, 0, 0, 0, 1]\n"close"\n[0.1, 0, 0, 0, 0, 0, 1]\n"open"\n')
    parsed = parse_trajectory_file(path)
    assert list(parsed.trajectory.gripper) == [2, 1] and parsed.end_action == "open"


def test_malformed_point_cloud(copy: Path) -> None:
    path = copy / "obj002" / "pointcloud_obj002_part_1"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([*lines[:4], "0.1,0.2", *lines[4:]]) + "\n")
    with pytest.raises(DataError, match=r"pointcloud_obj002_part_1:5: expected 3 or 6"):
        load_robobarista_layout(copy)
    path.write_text("\n".join([*lines[:1], "0.1,abc,0.3,1,2,3"]) + "\n")
    with pytest.raises(DataError, match=r"pointcloud_obj002_part_1:2: non-numeric"):
        read_point_cloud(path)
    path.write_text("0.1,0.2,0.3,1,2,300\n")
    with pytest.raises(DataError, match="colours must lie in 0–255"):
        read_point_cloud(path)
    path.unlink()
    with pytest.raises(DataError, match="pointcloud_obj002_part_1: point cloud file missing"):
        load_robobarista_layout(copy)


def test_malformed_yaml_and_structure(copy: Path) -> None:
    manual = copy / "obj001" / "manual_1.yaml"
    manual.write_text("steps:\n- [part_1, 'Push it.']\n- [part_1: oops\n")
    with pytest.raises(DataError, match=r"manual_1\.yaml:\d+: invalid YAML"):
        load_robobarista_layout(copy)
    manual.write_text("steps:\n- [part_9, 'Push it.']\n")
    with pytest.raises(DataError, match=r"manual_1\.yaml: step 1: part 'part_9' is not in obj001/info\.yaml"):
        load_robobarista_layout(copy)
    manual.write_text("stages: []\n")
    with pytest.raises(DataError, match=r"manual_1\.yaml: missing key 'steps'"):
        load_robobarista_layout(copy)


def test_entry_problems(copy: Path) -> None:
    ui = copy / "obj001" / "user_input" / "upload_a.yaml"
    ui.write_text("entries:\n  1:\n    part: part_1\n")
    with pytest.raises(DataError, match=r"upload_a\.yaml: entry 1: needs 'part' and 'uuid'"):
        load_robobarista_layout(copy)
    ui.write_text("entries:\n  1:\n    part: part_1\n    uuid: nothere\n")
    with pytest.raises(DataError, match=r"upload_a\.yaml: entry 1: no trajectory file"):
        load_robobarista_layout(copy)
    ui.write_text("entries:\n  1:\n    part: part_2\n    uuid: bbbb0001-0000-0000-0000-000000000001_1\n")
    with pytest.raises(DataError, match="already claimed for part 'part_2'"):  # upload_b says part_1
        load_robobarista_layout(copy)


def test_folds_problems(copy: Path, tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"folds\.json: cannot read"):
        load_robobarista_layout(tmp_path / "empty")
    (copy / "folds.json").write_text('{"obj001": 1,\n "obj002": }\n')
    with pytest.raises(DataError, match=r"folds\.json:2: invalid JSON"):
        load_robobarista_layout(copy)
    (copy / "folds.json").write_text('{"obj001": 1, "obj009": 2}')
    with pytest.raises(DataError, match=r"obj009: object directory listed in folds\.json is missing"):
        load_robobarista_layout(copy)


def test_ambiguous_pair_is_reported(copy: Path) -> None:
    # part_1 of obj002 is step 1 of manual_1 and step 2 of manual_2: a file with suffix _5 matches neither
    ui = copy / "obj002" / "user_input"
    shutil.copy(ui / "eeee0002-0000-0000-0000-000000000002_1", ui / "eeee0002-0000-0000-0000-000000000002_5")
    ds = load_robobarista_layout(copy)
    assert ds.extras["ambiguous_demos"] == ["eeee0002-0000-0000-0000-000000000002_5"]
    # an entry naming its manual and step decides
    (ui / "session.yaml").write_text(
        (ui / "session.yaml").read_text()
        + "  4:\n    part: part_1\n    uuid: zz_9\n    manual: manual_2\n    step: 2\n"
    )
    shutil.copy(ui / "eeee0002-0000-0000-0000-000000000002_1", ui / "zz_9")
    ds = load_robobarista_layout(copy)
    assert ds.demos[ds.demo_index["zz_9"]].pair_id == 4


def test_expert_naming(copy: Path) -> None:
    ex = copy / "obj002" / "expert"
    ex.mkdir()
    shutil.copy(copy / "obj003" / "expert" / "part_1", ex / "part_1")
    with pytest.raises(DataError, match="part 'part_1' has 2 pairs; name it part_1_<j>"):
        load_robobarista_layout(copy)
    (ex / "part_1").rename(ex / "part_1_2")
    ds = load_robobarista_layout(copy)
    assert ds.demos[ds.expert_of[4]].demo_id == "obj002/expert/part_1_2"
