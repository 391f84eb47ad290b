"""Tests of dme/trajectory.py: insertion, interpolation (lengths vs the data pack), normalisation (vs a slow
literal transcription of the tool's loop), encoding layout, decode, transforms.

Run: ``pytest tests/test_trajectory.py`` (set ``DME_REQUIRE_PACK=1`` to fail instead of skip without the pack).
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dme.data.robobarista_derived import default_pack_path
from dme.data.types import Trajectory
from dme.trajectory import (
    decode,
    encode,
    encode_batch,
    insert_gripper_changes,
    interpolate,
    invert_transform,
    matrix_to_quat,
    normalize_length,
    normalized_indices,
    quat_multiply,
    quat_to_matrix,
    transform,
    transform_inverse,
)

PACK = Path(os.environ.get("DME_PACK_DIR") or default_pack_path() or "../shared/data/robobarista-derived")


def _require_pack() -> Path:
    if not (PACK / "demos.jsonl").is_file():
        msg = f"data pack not found at {PACK} (set DME_REQUIRE_PACK=1 to make this a failure)"
        if os.environ.get("DME_REQUIRE_PACK") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return PACK


@pytest.fixture(scope="module")
def pack_demos() -> dict[str, Trajectory]:
    root = _require_pack()
    with open(root / "demos.jsonl") as f:
        demos = [json.loads(line) for line in f]
    return {d["demo_id"]: Trajectory.from_waypoints(d["waypoints"]) for d in demos}


def random_trajectory(rng: np.random.Generator, n: int, n_states: int = 3) -> Trajectory:
    g = np.sort(rng.integers(0, n_states, n)) if rng.random() < 0.5 else rng.integers(0, n_states, n)
    p = rng.normal(0, 0.05, (n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Trajectory(g.astype(np.int8), p, q)


# ------------------------------------------------------------------ insertion


def test_insert_gripper_changes_copies_previous_pose_with_new_state() -> None:
    p = np.arange(12, dtype=float).reshape(4, 3) / 100
    q = np.tile([0.0, 0.0, 0.0, 1.0], (4, 1))
    t = insert_gripper_changes(Trajectory(np.array([0, 0, 1, 0], np.int8), p, q))
    assert t.gripper.tolist() == [0, 0, 1, 1, 0, 0]
    np.testing.assert_array_equal(t.positions, p[[0, 1, 1, 2, 2, 3]])
    same = Trajectory(np.zeros(4, np.int8), p, q)
    assert insert_gripper_changes(same) is same


# ------------------------------------------------------------------ interpolation


def test_interpolate_steps_and_endpoints() -> None:
    # 5 cm straight along x, no rotation -> ceil(5) = 5 end-exclusive steps + the appended last point
    p = np.array([[0.0, 0, 0], [0.05, 0, 0]])
    q = np.tile([0.0, 0, 0, 1], (2, 1))
    t = interpolate(Trajectory(np.zeros(2, np.int8), p, q))
    assert len(t) == 6
    np.testing.assert_allclose(t.positions[:, 0], [0, 0.01, 0.02, 0.03, 0.04, 0.05], atol=1e-15)
    # 90° about z: ceil(90/5) = 18 steps; SLERP angles are multiples of 5°
    q2 = np.array([[0, 0, 0, 1.0], [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)]])
    t = interpolate(Trajectory(np.zeros(2, np.int8), np.zeros((2, 3)), q2))
    assert len(t) == 19
    angles = Rotation.from_quat(t.orientations).magnitude()
    np.testing.assert_allclose(np.degrees(angles), np.arange(19) * 5.0, atol=1e-9)
    # identical consecutive waypoints: n = 0 gives a single point
    t = interpolate(Trajectory(np.zeros(3, np.int8), np.zeros((3, 3)), np.tile([0.0, 0, 0, 1], (3, 1))))
    assert len(t) == 3


def test_interpolate_keeps_state_change_entries() -> None:
    p = np.array([[0.0, 0, 0], [0.03, 0, 0], [0.03, 0.02, 0]])
    q = np.tile([0.0, 0, 0, 1], (3, 1))
    t = interpolate(Trajectory(np.array([0, 1, 1], np.int8), p, q))
    # entries after insertion: wp0(open), copy wp0(closed), wp1(closed), wp2(closed)
    # wp0 kept (state change), copy->wp1: 3 steps, wp1->wp2: 2 steps, last appended
    assert t.gripper.tolist() == [0, 1, 1, 1, 1, 1, 1]
    np.testing.assert_allclose(t.positions[:2], [[0, 0, 0], [0, 0, 0]])


def test_interpolation_lengths_match_pack(pack_demos: dict[str, Trajectory]) -> None:
    lengths = {k: len(interpolate(t)) for k, t in pack_demos.items()}
    checked: set[str] = set()
    with open(PACK / "dtw_mt_reference.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 7627
    for r in rows:
        assert lengths[r["demo_a"]] == int(r["interp_len_a"]), r["demo_a"]
        assert lengths[r["demo_b"]] == int(r["interp_len_b"]), r["demo_b"]
        checked.update((r["demo_a"], r["demo_b"]))
    assert len(checked) > 1000  # the CSV covers most demos
    values = np.array(list(lengths.values()))
    assert (values.min(), int(np.median(values)), values.max()) == (7, 35, 120)  # pack README


# ------------------------------------------------------------------ normalisation


def slow_normalized_indices(gripper: list[int], length: int = 15) -> list[int]:
    """Literal transcription of the tool's get_length_normalized loop (Python 2 integer division)."""
    inter_len = len(gripper)
    avg_over_len = inter_len // length
    if inter_len <= length:
        out: list[int] = []
        for i in range(inter_len):
            if i == 0:
                out.extend([0] * (length - inter_len))
            out.append(i)
        return out
    normalized: list[int] = []
    p = inter_len - 1
    for _ in range(length):
        current = None
        middle = None
        last_change = None
        for j in range(avg_over_len):
            status = gripper[p]
            if j == 0:
                current = status
            if j == avg_over_len // 2:
                middle = p
            if current != status:
                current = status
                last_change = p
            p -= 1
        normalized.append(last_change if last_change is not None else middle)  # type: ignore[arg-type]
    return list(reversed(normalized))


def test_normalized_indices_match_slow_transcription() -> None:
    rng = np.random.default_rng(1)
    for L in [*range(1, 80), 119, 120, 200, 451]:
        for _ in range(5):
            if rng.random() < 0.5:
                g = rng.integers(0, 3, L)
            else:  # long runs, like real trajectories
                g = np.repeat(rng.integers(0, 3, 4), rng.integers(1, L + 1, 4))[:L]
                g = np.pad(g, (0, L - len(g)), mode="edge")
            assert normalized_indices(g.astype(np.int8)).tolist() == slow_normalized_indices(g.tolist()), (L, g)


def test_normalize_length_on_pack(pack_demos: dict[str, Trajectory]) -> None:
    for t in pack_demos.values():
        inter = interpolate(t)
        norm = normalize_length(inter)
        idx = slow_normalized_indices(inter.gripper.tolist())
        assert len(norm) == 15
        np.testing.assert_array_equal(norm.positions, inter.positions[idx])
        np.testing.assert_array_equal(norm.gripper, inter.gripper[idx])


def test_normalize_pads_short_front() -> None:
    t = Trajectory(np.array([0, 1, 1], np.int8), np.eye(3) * 0.01, np.tile([0.0, 0, 0, 1], (3, 1)))
    n = normalize_length(t)
    assert n.gripper.tolist() == [0] * 13 + [1, 1]
    np.testing.assert_array_equal(n.positions[:13], np.tile([0.01, 0.0, 0.0], (13, 1)))


# ------------------------------------------------------------------ encoding


def test_encode_layout_and_decode_roundtrip() -> None:
    rng = np.random.default_rng(2)
    for n in (1, 2, 7, 30):
        t = random_trajectory(rng, n)
        v = encode(t)
        assert v.shape == (150,) and v.dtype == np.float32
        rows = v.reshape(15, 10)
        norm = normalize_length(interpolate(t))
        np.testing.assert_array_equal(rows[:, :3], np.eye(3, dtype=np.float32)[norm.gripper])
        np.testing.assert_array_equal(rows[:, 3:6], norm.positions.astype(np.float32))
        np.testing.assert_array_equal(rows[:, 6:], norm.orientations.astype(np.float32))
        back = decode(v)
        assert len(back) == 15
        np.testing.assert_array_equal(back.gripper, norm.gripper)
        np.testing.assert_allclose(back.positions, norm.positions, atol=1e-7)
        np.testing.assert_allclose(back.orientations, norm.orientations, atol=1e-6)
        np.testing.assert_array_equal(encode(back, interpolated=True), v)  # 15 points: normalisation is identity
    batch = encode_batch([random_trajectory(rng, 5), random_trajectory(rng, 40)])
    assert batch.shape == (2, 150)
    assert encode_batch([]).shape == (0, 150)


def test_encode_pack_against_slow_reference(pack_demos: dict[str, Trajectory]) -> None:
    """All 1222 demos: encode == one-hot + pose rows of the slow normalisation of the interpolation."""
    trajs = list(pack_demos.values())
    got = encode_batch(trajs)
    for t, v in zip(trajs, got, strict=True):
        inter = interpolate(t)
        idx = slow_normalized_indices(inter.gripper.tolist())
        want = [[*np.eye(3)[inter.gripper[i]], *inter.positions[i], *inter.orientations[i]] for i in idx]
        np.testing.assert_array_equal(v, np.asarray(want, np.float32).reshape(-1))
    assert len(trajs) == 1222


# ------------------------------------------------------------------ transforms


def _random_transform(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return T


def test_quaternion_helpers() -> None:
    rng = np.random.default_rng(3)
    q1 = Rotation.random(20, random_state=1).as_quat()
    q2 = Rotation.random(20, random_state=2).as_quat()
    prod = quat_multiply(q1, q2)
    np.testing.assert_allclose(quat_to_matrix(prod), quat_to_matrix(q1) @ quat_to_matrix(q2), atol=1e-12)
    R = quat_to_matrix(q1)
    q_back = matrix_to_quat(R)
    np.testing.assert_allclose(np.abs(np.sum(q_back * q1, axis=1)), 1.0, atol=1e-12)
    T = _random_transform(rng)
    np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-12)


def test_transform_then_inverse_is_identity() -> None:
    rng = np.random.default_rng(4)
    t = random_trajectory(rng, 12)
    T = _random_transform(rng)
    moved = transform(t, T)
    np.testing.assert_allclose(moved.positions, (T[:3, :3] @ t.positions.T).T + T[:3, 3], atol=1e-12)
    # orientation: R(moved) = R_T · R(original)
    np.testing.assert_allclose(
        quat_to_matrix(moved.orientations), T[:3, :3] @ quat_to_matrix(t.orientations), atol=1e-12
    )
    back = transform_inverse(moved, T)
    np.testing.assert_array_equal(back.gripper, t.gripper)
    np.testing.assert_allclose(back.positions, t.positions, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(back.orientations * t.orientations, axis=1)), 1.0, atol=1e-12)
    with pytest.raises(ValueError, match="rotation"):
        transform(t, np.diag([1.0, 1.0, -1.0, 1.0]))
