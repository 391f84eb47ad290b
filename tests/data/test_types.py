"""Tests of the data model (dme/data/types.py): ``pytest tests/data/test_types.py``.

Every invalid value raises :class:`DataError` naming the field; valid values round-trip exactly.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from dme.data.types import (
    DataError,
    Demonstration,
    Gripper,
    Instruction,
    Manual,
    Pair,
    Part,
    Scene,
    Trajectory,
    Waypoint,
    check_unique,
)

Q0 = [0.0, 0.0, 0.0, 1.0]


def _traj(n: int = 3, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return Trajectory(rng.integers(0, 3, n), rng.normal(0, 0.1, (n, 3)), q / np.linalg.norm(q, axis=1, keepdims=True))


# ---- gripper --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "state"),
    [("open", 0), ("closed", 1), ("close", 1), ("holding", 2), ("hold", 2), (" Hold ", 2), ("CLOSE", 1),
     (0, 0), (np.int8(2), 2), (Gripper.CLOSED, 1)],
)  # fmt: skip
def test_gripper_aliases(value: object, state: int) -> None:
    assert Gripper.parse(value) == state


@pytest.mark.parametrize("value", ["grab", "", "opened", 3, -1, True, 1.0, None])
def test_unknown_gripper_state(value: object) -> None:
    with pytest.raises(DataError, match=r"^w\.g: unknown gripper state"):
        Gripper.parse(value, "w.g")


def test_gripper_labels_are_the_canonical_names() -> None:
    assert [g.label for g in Gripper] == ["open", "closed", "holding"]


# ---- waypoint -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"position": [0, np.nan, 0]}, r"waypoint\.position: contains NaN"),
        ({"position": [0, np.inf, 0]}, r"waypoint\.position: contains NaN or infinite"),
        ({"position": [0, 0]}, r"waypoint\.position: shape \(2,\) is not 3"),
        ({"position": [[0, 0, 0]]}, r"waypoint\.position: shape \(1, 3\) is not 3"),
        ({"position": ["a", 0, 0]}, r"waypoint\.position: not numeric"),
        ({"orientation": [0, 0, 0, 0.8]}, r"waypoint\.orientation: quaternion norm 0\.8 is not 1"),
        ({"orientation": [0, 0, 0, 0]}, r"waypoint\.orientation: quaternion norm 0 is not 1"),
        ({"orientation": [0, 0, 1]}, r"waypoint\.orientation: shape \(3,\) is not 4"),
        ({"orientation": [np.nan, 0, 0, 1]}, r"waypoint\.orientation: contains NaN"),
        ({"gripper": "grab"}, r"waypoint\.gripper: unknown gripper state 'grab'"),
    ],
)
def test_waypoint_errors_name_the_field(kwargs: dict, message: str) -> None:
    args = {"gripper": "open", "position": [0, 0, 0], "orientation": Q0} | kwargs
    with pytest.raises(DataError, match="^" + message):
        Waypoint(**args)


def test_waypoint_normalises_near_unit_quaternion_and_copies() -> None:
    pos = np.array([0.1, 0.2, 0.3])
    w = Waypoint("hold", pos, [0, 0, 0, 1.0005])
    assert w.gripper is Gripper.HOLDING
    np.testing.assert_array_equal(w.orientation, Q0)
    pos[0] = 9.0
    assert w.position[0] == 0.1  # no aliasing of the caller's array


# ---- trajectory -----------------------------------------------------------------------------------------


def test_trajectory_arrays_are_typed_read_only_copies() -> None:
    pos = np.zeros((2, 3))
    t = Trajectory(["open", "close"], pos, [Q0, Q0])
    assert t.gripper.dtype == np.int8 and t.positions.dtype == np.float64 and len(t) == 2
    assert list(t.gripper) == [0, 1]
    assert pos.flags.writeable and not t.positions.flags.writeable and t.positions is not pos
    with pytest.raises(ValueError, match="read-only"):
        t.positions[0, 0] = 1.0


@pytest.mark.parametrize(
    ("gripper", "positions", "orientations", "message"),
    [
        ([], [], [], r"trajectory: has no waypoints"),
        ([], np.zeros((0, 3)), np.zeros((0, 4)), r"trajectory: has no waypoints"),
        ([0, 0], [[0, 0, 0], [0, np.nan, 0]], [Q0, Q0], r"trajectory\.positions: contains NaN"),
        ([0, 0], [[0, 0], [0, 0]], [Q0, Q0], r"trajectory\.positions: shape \(2, 2\) is not N×3"),
        ([0, 0], [[0, 0, 0]] * 2, [Q0], r"trajectory\.orientations: shape \(1, 4\) is not 2×4"),
        ([0, 0], [[0, 0, 0]] * 2, [Q0, [0, 0, 0, 2]], r"trajectory\.orientations\[1\]: quaternion norm 2 is not 1"),
        ([0, 0], [[0, 0, 0]] * 2, [Q0, [np.inf, 0, 0, 1]], r"trajectory\.orientations: contains NaN or infinite"),
        ([0], [[0, 0, 0]] * 2, [Q0, Q0], r"trajectory\.gripper: shape \(1,\) does not match 2 waypoints"),
        ([0, 3], [[0, 0, 0]] * 2, [Q0, Q0], r"trajectory\.gripper\[1\]: unknown gripper state 3"),
        (np.array([0, -1], np.int8), [[0, 0, 0]] * 2, [Q0, Q0], r"trajectory\.gripper\[1\]: unknown gripper state -1"),
        (["open", "grab"], [[0, 0, 0]] * 2, [Q0, Q0], r"trajectory\.gripper\[1\]: unknown gripper state 'grab'"),
        ([0.0, 1.0], [[0, 0, 0]] * 2, [Q0, Q0], r"trajectory\.gripper\[0\]: unknown gripper state"),
    ],
)
def test_trajectory_errors_name_the_field(gripper, positions, orientations, message: str) -> None:
    with pytest.raises(DataError, match="^" + message):
        Trajectory(np.asarray(gripper), positions, orientations)


def test_from_waypoints_errors_name_the_waypoint() -> None:
    good = {"gripper": "open", "position": [0, 0, 0], "orientation": Q0}
    with pytest.raises(DataError, match=r"^waypoint\[1\]: missing field 'orientation'"):
        Trajectory.from_waypoints([good, {"gripper": "open", "position": [0, 0, 0]}])
    with pytest.raises(DataError, match=r"^waypoint\[2\]\.orientation: quaternion norm 0\.5"):
        Trajectory.from_waypoints([good, good, good | {"orientation": [0, 0, 0, 0.5]}])
    with pytest.raises(DataError, match=r"^waypoint\[1\]\.gripper: unknown gripper state 'shut'"):
        Trajectory.from_waypoints([good, good | {"gripper": "shut"}])
    with pytest.raises(DataError, match=r"^trajectory: has no waypoints"):
        Trajectory.from_waypoints([])


def test_round_trip_to_dicts_from_waypoints_is_exact() -> None:
    for seed in range(50):
        t = _traj(7, seed)
        dicts = t.to_dicts()
        assert {d["gripper"] for d in dicts} <= {"open", "closed", "holding"}
        back = Trajectory.from_waypoints(json.loads(json.dumps(dicts)))  # through JSON as well
        assert back.fingerprint() == t.fingerprint(), seed
        assert Trajectory.from_waypoints(t.waypoints).fingerprint() == t.fingerprint()
        again = Trajectory(t.gripper, t.positions, t.orientations)
        assert again.fingerprint() == t.fingerprint()  # normalising is idempotent


def test_aliases_in_dicts_come_back_canonical() -> None:
    t = Trajectory.from_waypoints([{"gripper": g, "position": [0, 0, 0], "orientation": Q0} for g in ("hold", "close")])
    assert [d["gripper"] for d in t.to_dicts()] == ["holding", "closed"]


def test_fingerprint_distinguishes_state_and_pose() -> None:
    t = _traj(4)
    g = t.gripper.copy()
    g[0] = (g[0] + 1) % 3
    assert Trajectory(g, t.positions, t.orientations).fingerprint() != t.fingerprint()
    p = t.positions.copy()
    p[3, 2] += 1e-12
    assert Trajectory(t.gripper, p, t.orientations).fingerprint() != t.fingerprint()


# ---- part, instruction, manual, scene, pair -------------------------------------------------------------


def test_part_validation() -> None:
    pts = np.zeros((5, 3))
    part = Part("knob", pts, colors=np.ones((5, 3)))
    assert part.points.dtype == np.float32 and part.colors.dtype == np.float32
    np.testing.assert_array_equal(part.frame, np.eye(4))
    with pytest.raises(DataError, match=r"^part\[knob\]\.points: empty point cloud"):
        Part("knob", np.zeros((0, 3)))
    with pytest.raises(DataError, match=r"^part\[knob\]\.points: contains NaN"):
        Part("knob", [[0, 0, np.nan]])
    with pytest.raises(DataError, match=r"^part\[knob\]\.points: shape \(5, 2\)"):
        Part("knob", np.zeros((5, 2)))
    with pytest.raises(DataError, match=r"^part\[knob\]\.colors: shape \(4, 3\) is not 5×3"):
        Part("knob", pts, colors=np.ones((4, 3)))
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(DataError, match=r"^part\[knob\]\.frame: rotation block is not a proper rotation"):
        Part("knob", pts, frame=mirror)
    bad_row = np.eye(4)
    bad_row[3, 0] = 1.0
    with pytest.raises(DataError, match=r"^part\[knob\]\.frame: last row must be"):
        Part("knob", pts, frame=bad_row)


def test_instruction() -> None:
    ins = Instruction("Push the Button, then pull.")
    assert ins.tokens == ("push", "the", "button", "then", "pull")
    assert Instruction(None, ["push", "?7"]).tokens == ("push", "?7")
    assert Instruction("Push it", ("it", "push")).tokens == ("it", "push")  # given tokens win (bag-of-words packs)
    for text, message in [("   ", "instruction.text: empty"), (None, "instruction: neither text nor tokens")]:
        with pytest.raises(DataError, match="^" + message):
            Instruction(text)
    with pytest.raises(DataError, match=r"^instruction\.text: expected a string, got int"):
        Instruction(5)  # type: ignore[arg-type]
    with pytest.raises(DataError, match=r"^instruction\.tokens: expected a sequence of words, got a string"):
        Instruction(None, "push")  # type: ignore[arg-type]
    with pytest.raises(DataError, match=r"^instruction\.tokens: every token must be a non-empty string"):
        Instruction(None, ("push", ""))


def test_manual_needs_steps() -> None:
    assert Manual("m", "obj001", (3, 1)).steps == (3, 1)
    with pytest.raises(DataError, match=r"^manual\[m\]\.steps: a manual needs at least one step"):
        Manual("m", "obj001", ())


def test_scene_validation() -> None:
    pts = np.zeros((4, 3))
    s = Scene("obj1", pts, np.array([0, -1, -2, 1]), ("a", "b"))
    assert s.labels.dtype == np.int32 and s.sensor_origin.shape == (3,)
    with pytest.raises(DataError, match=r"^scene\[obj1\]\.labels: label out of range"):
        Scene("obj1", pts, np.array([0, -3, 0, 0]), ("a",))
    with pytest.raises(DataError, match=r"^scene\[obj1\]\.labels: label out of range"):
        Scene("obj1", pts, np.array([0, 0, 0, 1]), ("a",))
    with pytest.raises(DataError, match=r"^scene\[obj1\]\.labels: need one integer label per point"):
        Scene("obj1", pts, np.zeros(4), ("a",))
    with pytest.raises(DataError, match=r"^scene\[obj1\]\.labels: need one integer label per point"):
        Scene("obj1", pts, np.zeros(3, int), ("a",))
    with pytest.raises(DataError, match=r"^scene\[obj1\]\.points: empty point cloud"):
        Scene("obj1", np.zeros((0, 3)), np.zeros(0, int), ())
    with pytest.raises(DataError, match=r"^scene\[obj1\]\.sensor_origin: shape"):
        Scene("obj1", pts, np.zeros(4, int), ("a",), sensor_origin=[0, 0])


def test_pair_needs_cloud_or_grid_of_the_right_shape() -> None:
    ins = Instruction("push")
    with pytest.raises(DataError, match=r"^pair\[3\]: needs a part point cloud or a precomputed grid"):
        Pair(3, "obj1", ins)
    with pytest.raises(DataError, match=r"^pair\[3\]\.grid: shape \(10, 10\) is not 10×10×10"):
        Pair(3, "obj1", ins, grid=np.zeros((10, 10)))
    with pytest.raises(DataError, match=r"^pair\[3\]\.grid: contains NaN"):
        Pair(3, "obj1", ins, grid=np.full((10, 10, 10), np.nan))
    p = Pair(3, "obj1", ins, grid=np.zeros((10, 10, 10), np.float64))
    assert p.grid.dtype == np.float32


def test_demonstration_and_unique_ids() -> None:
    d = Demonstration("a", 0, _traj())
    assert not d.expert
    check_unique(["a", "b"], "demos")
    with pytest.raises(DataError, match=r"^demos: duplicate id 'a'"):
        check_unique(["a", "b", "a"], "demos")
