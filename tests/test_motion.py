"""The motion-kind classifier on constructed trajectories and on the synthetic generator's expert demos.

pytest tests/test_motion.py
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dme.data.scene_set import MOTION_KINDS
from dme.data.synthetic import SyntheticConfig, generate
from dme.data.synthetic.motions import MOTIONS
from dme.data.types import Trajectory
from dme.motion import SYNTHETIC_KINDS, contact_phase, motion_kind
from dme.trajectory import interpolate, normalize_length, transform

# a tool pointing into a front face (part frame: z = outward normal): approach axis −z
INTO = Rotation.from_matrix(np.column_stack([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]))  # approach, closing, their ×


def _traj(grip: list[int], pos: list[list[float]], rot: list[Rotation] | None = None) -> Trajectory:
    rots = rot or [INTO] * len(pos)
    return Trajectory(np.array(grip, np.int8), np.array(pos, float), np.stack([r.as_quat() for r in rots]))


def _front_face(yaw_deg: float = 0.0, at: tuple[float, float, float] = (0.3, -0.5, 0.8)) -> np.ndarray:
    """T_scene_part of a vertical face whose normal points along −y rotated by ``yaw`` about world z (x = the
    user's right, y = world up, z = out of the face)."""
    T = np.eye(4)
    R = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # columns x=(1,0,0), y=(0,0,1), z=(0,-1,0)
    T[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix() @ R
    T[:3, 3] = at
    return T


def _grasp(moves: list[list[float]], rots: list[Rotation] | None = None) -> Trajectory:
    """Open approach to (0,0,0.02), close, the given closed moves, open, retreat."""
    pos = [[0, 0, 0.15], [0, 0, 0.02], [0, 0, 0.02], *moves, moves[-1], [moves[-1][0], moves[-1][1], 0.2]]
    grip = [0, 0, 1] + [1] * len(moves) + [0, 0]
    r = None
    if rots is not None:
        r = [INTO, INTO, INTO, *rots, rots[-1], rots[-1]]
    return _traj(grip, pos, r)


@pytest.mark.parametrize("yaw", [0.0, 35.0, -120.0])
def test_constructed_kinds_on_a_front_face(yaw: float) -> None:
    T = _front_face(yaw)

    def kind(t: Trajectory) -> str:
        return motion_kind(transform(t, T), T)

    assert kind(_grasp([[0, 0, 0.06], [0, 0, 0.12]])) == "pull"
    assert kind(_grasp([[0, 0, -0.03], [0, 0, -0.08]])) == "push"
    assert kind(_grasp([[0, 0.03, 0.02], [0, 0.07, 0.02]])) == "lift"
    assert kind(_grasp([[0, -0.03, 0.02], [0, -0.07, 0.02]])) == "push_down"
    assert kind(_grasp([[0.04, 0, 0.02], [0.09, 0, 0.02]])) == "slide"
    # a knob turned about the normal: seen facing the part, a negative angle about +z is clockwise
    assert kind(_grasp([[0, 0, 0.02]] * 3, [Rotation.from_rotvec([0, 0, -a]) * INTO for a in (0.5, 1.0, 1.6)])) == (
        "turn_cw"
    )
    assert kind(_grasp([[0, 0, 0.02]] * 3, [Rotation.from_rotvec([0, 0, a]) * INTO for a in (0.5, 1.0, 1.6)])) == (
        "turn_ccw"
    )
    # a press with closed fingers: in along the tool axis and back out
    press = _traj([1] * 5, [[0, 0, 0.15], [0, 0, 0.03], [0, 0, 0.0], [0, 0, 0.03], [0, 0, 0.12]])
    assert kind(press) == "press"


def test_noisy_press_is_a_press_and_a_noisy_slide_is_not() -> None:
    """Crowd-like pose noise (the tool axis drifting by several degrees, jittered positions) breaks the approach
    stripping; the press test on the bottom of the stroke still finds the press."""
    rng = np.random.default_rng(0)
    T = _front_face(20.0)
    z = np.r_[np.linspace(0.15, 0.0, 10), np.linspace(0.01, 0.12, 6)]
    for _ in range(20):
        pos = np.c_[rng.normal(0, 0.002, (len(z), 2)), z + rng.normal(0, 0.001, len(z))]
        drift = Rotation.from_rotvec(rng.normal(0, np.radians(4), 3))
        rots = [Rotation.from_rotvec(drift.as_rotvec() * f) * INTO for f in np.linspace(0, 1, len(z))]
        t = _traj([1] * len(z), pos.tolist(), rots)
        assert motion_kind(transform(t, T), T) == "press"
        slid = pos.copy()
        slid[9:13, 2] = slid[9, 2]
        slid[9:13, 0] += [0.0, 0.02, 0.04, 0.06]  # at the bottom it moves 6 cm sideways
        assert motion_kind(transform(_traj([1] * len(z), slid.tolist(), rots), T), T) != "press"


def test_a_press_that_goes_deep_is_a_push() -> None:
    """The same in-and-out stroke: a button's bottom is millimetres inside the mounting plane, a drawer pushed shut
    goes in by as far as it was open (PUSH_DEPTH between)."""
    T = _front_face(10.0)
    for bottom, kind in ((0.0, "press"), (-0.02, "press"), (-0.08, "push"), (-0.2, "push")):
        z = [0.15, bottom + 0.03, bottom, bottom + 0.03, 0.12]
        t = _traj([1] * 5, [[0, 0, v] for v in z])
        assert motion_kind(transform(t, T), T) == kind, bottom


def test_household_experts_pushing_shut_are_pushes() -> None:
    """The household world's experts closing drawers and doors (held, pushed in, let go) get push."""
    ds = generate(SyntheticConfig(n_objects=30, points_per_scene=300, world="household"))
    pairs = {p.pair_id: p for p in ds.pairs}
    kinds = [
        motion_kind(transform(normalize_length(interpolate(d.trajectory)), pairs[d.pair_id].part.frame),
                    pairs[d.pair_id].part.frame)
        for d in ds.demos
        if d.expert and pairs[d.pair_id].motion in ("drawer_push_closed", "door_push_closed")
    ]  # fmt: skip
    assert len(kinds) >= 10
    assert np.mean([k == "push" for k in kinds]) >= 0.7, kinds


def test_horizontal_face_normal_is_up() -> None:
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 0.9]  # a top face: z = world up
    assert motion_kind(transform(_grasp([[0, 0, 0.06], [0, 0, 0.1]]), T), T) == "lift"
    assert motion_kind(transform(_grasp([[0, 0, -0.02], [0, 0, -0.06]]), T), T) == "push_down"
    assert motion_kind(transform(_grasp([[0.05, 0, 0.02], [0.1, 0.02, 0.02]]), T), T) == "slide"


def test_contact_phase_of_a_closed_finger_slide() -> None:
    # closed throughout: approach along the tool axis (stripped), a sideways slide, retreat back along the axis
    t = _traj([1] * 5, [[0, 0, 0.15], [0, 0, 0.03], [0, 0, 0.01], [0.06, 0, 0.01], [0.06, 0, 0.12]])
    assert contact_phase(t) == (2, 3)
    assert motion_kind(transform(t, _front_face()), _front_face()) == "slide"


def test_bad_frame_is_refused() -> None:
    t = _grasp([[0, 0, 0.06]])
    with pytest.raises(ValueError, match="4×4"):
        motion_kind(t, np.eye(3))
    with pytest.raises(ValueError, match="up"):
        motion_kind(t, np.eye(4), up=(0, 0, 0))


def test_mapping_covers_the_generator() -> None:
    assert set(SYNTHETIC_KINDS) == set(MOTIONS)
    assert all(k in MOTION_KINDS for ks in SYNTHETIC_KINDS.values() for k in ks)


def test_agreement_on_synthetic_experts() -> None:
    """Experts of unambiguous labels get their kind ≥ 90 % of the time (raw keyframes and the 15 normalised
    waypoints the library serves); ambiguous labels get one of their kinds ≥ 75 %."""
    ds = generate(SyntheticConfig(n_objects=40, points_per_scene=500))
    pairs = {p.pair_id: p for p in ds.pairs}
    hits = {"single": [], "several": []}
    for d in ds.demos:
        p = pairs[d.pair_id]
        kinds = SYNTHETIC_KINDS[p.motion]
        if not d.expert or not kinds:
            continue
        T = p.part.frame
        for t in (d.trajectory, normalize_length(interpolate(d.trajectory))):
            hits["single" if len(kinds) == 1 else "several"].append(motion_kind(transform(t, T), T) in kinds)
    assert len(hits["single"]) > 50
    assert np.mean(hits["single"]) >= 0.9, np.mean(hits["single"])
    assert np.mean(hits["several"]) >= 0.75, np.mean(hits["several"])
