"""Fitting a retrieved trajectory to the observed part before it is executed: a turn about the part's own axis, and
a grasp that reaches the part.

    from dme.geometry.grasp_fit import GraspFitConfig, fit_to_part
    fitted, info = fit_to_part(trajectory_part, segment_points_part, is_panel=False)
    info.turn_aligned, info.twist_deg, info.lowered_m        # what changed (nothing: the trajectory comes back)

Everything is in the part frame of :mod:`dme.segmentation.frames` (z = the outward normal of the body behind the
part, the origin on the body surface below the part's centroid). The demonstration was recorded on another part by
a person; two of its differences from the observed part break an execution that is otherwise right:

1. **A turn about the part's axis** (``align_turns``). A demonstration whose contact phase is a turn (the reading
   of :func:`dme.motion.motion_kind`: the tool rotates at least ``TURN_DEG`` about an axis within 45° of the
   normal) also tilts and swings the wrist. A knob only turns about its axis: the swing strains the grasp until
   the fingers slip, and the knob turns short. Each held waypoint's rotation since the phase started is replaced
   by its twist about z (the swing–twist decomposition: the twist angle is 2·atan2(q_z, q_w) of the relative
   quaternion), its position turned by that twist about the part's z axis through the frame origin; the waypoints
   after the phase follow the phase's last pose rigidly, the ones before it stay.
2. **A turn's grasp reaches the part** (``grasp_depth``). The gripper closes where the demonstration's did
   relative to its part frame; on a knob lower than the demonstrated one the fingers close above it and turn
   air. When the waypoint where the gripper first closes (open → closed / holding) lies
   higher than ``grasp_depth`` below the observed segment's top (its ``top_percentile`` of z, robust to a few
   stray points), the whole trajectory is lowered along z to that height. Only for a turn (a handle is pulled
   from the front, where the grasp's height above the face matters less; lowering every grasp on a feature
   candidate did worse in closed loop, docs/sim-eval.md), and only on a feature candidate: a panel
   (:mod:`dme.segmentation.panels`) is a face, and below its top is inside the drawer.

Neither is in the paper (it executed the transferred trajectory as it came). Off in the dataclass defaults of the
callers; the service (``DME_FIT_GRASP``), ``dme evaluate-scenes --fit-grasp`` and ``dme sim-eval --fit-grasp`` turn
it on; docs/sim-eval.md has what it does to closed-loop success.

Run the tests: ``pytest tests/geometry/test_grasp_fit.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from dme.data.types import Gripper, Trajectory
from dme.motion import contact_phase, phase_turn


@dataclass(frozen=True)
class GraspFitConfig:
    """What :func:`fit_to_part` may change (lengths in metres)."""

    align_turns: bool = True
    grasp_depth: float = 0.01  # a turn's closing waypoint at most this far below the segment's top; 0 = never lowered
    top_percentile: float = 98.0  # the segment's top: this percentile of its points' z (part frame)


@dataclass(frozen=True)
class GraspFitInfo:
    """What :func:`fit_to_part` changed."""

    turn_aligned: bool = False
    twist_deg: float = 0.0  # the aligned turn's twist about z over the contact phase (signed, ccw seen from outside)
    lowered_m: float = 0.0  # how far the (turn) trajectory was lowered along z (≥ 0)

    @property
    def changed(self) -> bool:
        return self.turn_aligned or self.lowered_m > 0

    def to_json(self) -> dict[str, float | bool]:
        return {"turn_aligned": self.turn_aligned, "twist_deg": round(self.twist_deg, 2),
                "lowered_m": round(self.lowered_m, 5)}  # fmt: skip


def turn_phase(traj: Trajectory) -> tuple[int, int] | None:
    """(first, last) waypoint of the contact phase when it is a turn about the part's normal (the test of
    :func:`dme.motion.motion_kind`), else None; part frame."""
    i0, i1 = contact_phase(traj)
    return None if phase_turn(traj, i0, i1) is None else (i0, i1)


def twist_angles(relative: Rotation) -> np.ndarray:
    """The twist about z (radians, in (−π, π]) of each rotation: 2·atan2(q_z, q_w)."""
    q = np.atleast_2d(relative.as_quat())  # xyzw
    a = 2.0 * np.arctan2(q[:, 2], q[:, 3])
    return (a + np.pi) % (2 * np.pi) - np.pi


def align_turn(traj: Trajectory) -> tuple[Trajectory, float] | None:
    """The trajectory with its turn about z only (the module docstring, 1) and the phase's twist in degrees; None
    when its contact phase is not a turn."""
    phase = turn_phase(traj)
    if phase is None:
        return None
    i0, i1 = phase
    P = np.asarray(traj.positions, np.float64).copy()
    rot = Rotation.from_quat(np.asarray(traj.orientations, np.float64))
    q = rot.as_quat()
    theta = np.unwrap(twist_angles(rot[i0 : i1 + 1] * rot[i0].inv()))  # a turn past 180° keeps counting
    turns = Rotation.from_rotvec(np.outer(theta, [0.0, 0.0, 1.0]))
    new_rot = turns * rot[i0]
    new_pos = turns.apply(np.tile(P[i0], (len(theta), 1)))
    q[i0 : i1 + 1] = new_rot.as_quat()
    old_end_r, old_end_p = rot[i1], P[i1].copy()
    P[i0 : i1 + 1] = new_pos
    if i1 + 1 < len(P):  # after the phase: rigidly with the phase's last pose
        rel = new_rot[-1] * old_end_r.inv()
        after = rot[i1 + 1 :]
        q[i1 + 1 :] = (rel * after).as_quat()
        P[i1 + 1 :] = new_pos[-1] + rel.apply(P[i1 + 1 :] - old_end_p)
    return Trajectory(np.asarray(traj.gripper).copy(), P, q), float(np.degrees(theta[-1]))


def first_grasp(traj: Trajectory) -> int | None:
    """The first waypoint where the gripper closes after being open, or None."""
    g = np.asarray(traj.gripper)
    for k in range(1, len(g)):
        if g[k] != Gripper.OPEN and g[k - 1] == Gripper.OPEN:
            return k
    return None


def fit_to_part(
    traj: Trajectory, segment_points: np.ndarray, is_panel: bool = False, config: GraspFitConfig | None = None
) -> tuple[Trajectory, GraspFitInfo]:
    """``traj`` (part frame) fitted to the observed segment ``segment_points`` (part frame, (n, 3)); see the module
    docstring. The trajectory comes back unchanged (the same object) when nothing applies."""
    cfg = config or GraspFitConfig()
    out, aligned, twist, lowered = traj, False, 0.0, 0.0
    if cfg.align_turns:
        turned = align_turn(traj)
        if turned is not None:
            (out, twist), aligned = turned, True
    pts = np.asarray(segment_points, np.float64).reshape(-1, 3)
    k = first_grasp(out)
    turn = aligned or (turn_phase(traj) is not None)
    if cfg.grasp_depth > 0 and turn and not is_panel and k is not None and len(pts):
        top = float(np.percentile(pts[:, 2], cfg.top_percentile))
        dz = top - cfg.grasp_depth - float(out.positions[k, 2])
        if dz < 0:
            P = np.asarray(out.positions, np.float64).copy()
            P[:, 2] += dz
            out, lowered = Trajectory(np.asarray(out.gripper).copy(), P, np.asarray(out.orientations).copy()), -dz
    return out, GraspFitInfo(aligned, twist, lowered)
