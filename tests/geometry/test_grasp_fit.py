"""dme.geometry.grasp_fit: the twist against a brute-force closest rotation about z; an aligned turn is a rotation
about the part's axis that keeps the rest of the trajectory; the grasp is lowered onto the segment's top only when
it would close above it, and never on a panel."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dme.data.types import Gripper, Trajectory
from dme.geometry.grasp_fit import GraspFitConfig, align_turn, first_grasp, fit_to_part, twist_angles
from dme.motion import motion_kind

O, C, H = int(Gripper.OPEN), int(Gripper.CLOSED), int(Gripper.HOLDING)
DOWN = Rotation.from_euler("y", 90, degrees=True)  # tool x (approach) along −z: from above, onto a face


def _knob_turn(tilt_deg: float = 30.0, turn_deg: float = 90.0, grasp=(0.01, -0.005, 0.03)) -> Trajectory:
    """Approach from above, close, turn by ``turn_deg`` about an axis ``tilt_deg`` off the normal through a point
    1 cm beside the grasp (a wobbling wrist), let go and back off (part frame)."""
    g = np.asarray(grasp, np.float64)
    axis = Rotation.from_euler("x", tilt_deg, degrees=True).apply([0.0, 0.0, 1.0])
    pivot = g + np.array([0.01, 0.0, 0.0])
    grip, pos, rot = [O, O, C], [g + np.array([0, 0, 0.1]), g + np.array([0, 0, 0.04]), g], [DOWN, DOWN, DOWN]
    for s in np.linspace(0, 1, 7)[1:]:
        r = Rotation.from_rotvec(axis * np.radians(turn_deg) * s)
        grip.append(H)
        pos.append(pivot + r.apply(g - pivot))
        rot.append(r * DOWN)
    grip += [O, O]
    pos += [pos[-1], pos[-1] + rot[-1].apply([-0.08, 0, 0])]
    rot += [rot[-1], rot[-1]]
    return Trajectory(np.array(grip, np.int8), np.stack(pos), np.stack([r.as_quat() for r in rot]))


def _pull(grasp_z: float = 0.03) -> Trajectory:
    """Approach a handle along −z, close, pull 10 cm out along +z, let go."""
    front = Rotation.from_euler("y", 90, degrees=True)
    pos = [[0, 0, grasp_z + 0.1], [0, 0, grasp_z], [0, 0, grasp_z], [0, 0, grasp_z + 0.05], [0, 0, grasp_z + 0.1],
           [0, 0, grasp_z + 0.1]]  # fmt: skip
    grip = [O, O, C, H, H, O]
    return Trajectory(np.array(grip, np.int8), np.array(pos, np.float64), np.tile(front.as_quat(), (6, 1)))


def test_twist_is_the_closest_rotation_about_z() -> None:
    rots = Rotation.random(200, random_state=0)
    grid = np.radians(np.arange(-180.0, 180.0, 0.05))
    qz = np.stack([np.zeros_like(grid), np.zeros_like(grid), np.sin(grid / 2), np.cos(grid / 2)], axis=1)
    got = twist_angles(rots)
    for q, a in zip(rots.as_quat(), got, strict=True):
        ref = grid[int(np.argmax(np.abs(qz @ q)))]  # the rotation about z nearest in the quaternion metric
        d = (a - ref + np.pi) % (2 * np.pi) - np.pi
        assert abs(d) < np.radians(0.1)


@pytest.mark.parametrize("tilt", [0.0, 20.0, 40.0])
@pytest.mark.parametrize("turn", [-120.0, 60.0])
def test_an_aligned_turn_turns_about_the_axis_only(tilt: float, turn: float) -> None:
    traj = _knob_turn(tilt, turn)
    aligned, twist = align_turn(traj)
    rot = Rotation.from_quat(aligned.orientations)
    # the held waypoints: rotations about z since the grasp, at the grasp's radius and height about the z axis
    for k in range(3, 9):
        rv = (rot[k] * rot[2].inv()).as_rotvec()
        assert np.linalg.norm(rv[:2]) < 1e-9
        assert np.linalg.norm(aligned.positions[k, :2]) == pytest.approx(np.linalg.norm(traj.positions[2, :2]))
        assert aligned.positions[k, 2] == pytest.approx(traj.positions[2, 2])
    # the twist is the original's, and the kind (and its sense) is kept
    # a turn θ about an axis tilted by α from z twists by 2·atan(tan(θ/2)·cos α) about z
    expected = 2 * np.degrees(np.arctan(np.tan(np.radians(turn) / 2) * np.cos(np.radians(tilt))))
    assert twist == pytest.approx(expected, abs=1e-6)
    assert motion_kind(aligned, np.eye(4)) == motion_kind(traj, np.eye(4))
    # before the phase nothing moves; after it the retreat keeps its pose relative to the last held waypoint
    np.testing.assert_allclose(aligned.positions[:3], traj.positions[:3])
    np.testing.assert_allclose(aligned.orientations[:3], traj.orientations[:3])
    for t in (traj, aligned):
        r = Rotation.from_quat(t.orientations)
        rel = r[8].inv().apply(t.positions[10] - t.positions[8])
        np.testing.assert_allclose(rel, [-0.08, 0, 0], atol=1e-9)
    np.testing.assert_array_equal(aligned.gripper, traj.gripper)


def test_what_is_not_a_turn_is_left_alone() -> None:
    pull = _pull()
    assert align_turn(pull) is None
    out, info = fit_to_part(pull, np.array([[0.0, 0.0, 0.05], [0.01, 0.0, 0.045]]))
    assert out is pull and not info.changed


def _knob(n: int = 500) -> np.ndarray:
    rng = np.random.default_rng(1)
    return np.column_stack([rng.uniform(-0.03, 0.03, n), rng.uniform(-0.03, 0.03, n), rng.uniform(0, 0.05, n)])


def test_a_turn_grasped_above_the_part_is_lowered_onto_it() -> None:
    knob = _knob()
    top = float(np.percentile(knob[:, 2], 98))
    traj = _knob_turn(0.0, 90.0, grasp=(0.0, 0.0, 0.09))  # demonstrated on a knob 4 cm taller
    cfg = GraspFitConfig(align_turns=False, grasp_depth=0.01)
    out, info = fit_to_part(traj, knob, config=cfg)
    k = first_grasp(traj)
    assert k == 2
    assert out.positions[k, 2] == pytest.approx(top - 0.01)
    assert info.lowered_m == pytest.approx(traj.positions[k, 2] - (top - 0.01)) and not info.turn_aligned
    np.testing.assert_allclose(out.positions - traj.positions, [[0, 0, -info.lowered_m]] * len(traj.positions))
    np.testing.assert_allclose(out.orientations, traj.orientations)
    # already low enough, on a panel, or the step off: unchanged
    low = _knob_turn(0.0, 90.0, grasp=(0.0, 0.0, 0.02))
    for t, panel, c in [(low, False, cfg), (traj, True, cfg), (traj, False, GraspFitConfig(False, grasp_depth=0))]:
        same, i = fit_to_part(t, knob, is_panel=panel, config=c)
        assert same is t and not i.changed


def test_only_a_turn_is_lowered() -> None:
    knob = _knob()
    for t in (_pull(grasp_z=0.09), Trajectory(np.full(6, C, np.int8), _pull(0.09).positions, _pull(0.09).orientations)):
        same, info = fit_to_part(t, knob)
        assert same is t and not info.changed


def test_a_turn_is_aligned_and_lowered_together() -> None:
    traj = _knob_turn(30.0, 90.0, grasp=(0.0, 0.0, 0.09))
    knob = np.column_stack([np.zeros(50), np.zeros(50), np.linspace(0, 0.05, 50)])
    out, info = fit_to_part(traj, knob)
    assert info.turn_aligned and info.lowered_m > 0
    aligned, _ = align_turn(traj)
    np.testing.assert_allclose(out.positions, aligned.positions - [0, 0, info.lowered_m])
    off, _ = fit_to_part(traj, knob, config=GraspFitConfig(align_turns=False, grasp_depth=0))
    assert off is traj


def test_a_turn_past_half_a_revolution_reports_its_whole_twist() -> None:
    traj = _knob_turn(0.0, 270.0)  # six held steps of 45° about the normal
    aligned, twist = align_turn(traj)
    assert twist == pytest.approx(270.0)
    r = Rotation.from_quat(aligned.orientations).as_matrix()  # already about z: the orientations are kept
    np.testing.assert_allclose(r, Rotation.from_quat(traj.orientations).as_matrix(), atol=1e-12)
