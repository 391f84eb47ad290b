"""What a trajectory does to its part, from its geometry: one of the scene sets' motion kinds.

    from dme.motion import motion_kind
    kind = motion_kind(trajectory_in_scene, T_scene_part, up=(0, 0, 1))   # "press", "pull", "turn_cw", ...

How (all in the part frame: z = the part's outward normal, ``up`` = the scene's up axis mapped into it):

1. the contact phase: with a grasp (an open waypoint before a closed/holding run) the longest closed/holding run;
   a run that starts the trajectory (pressing or sliding with closed fingers) loses its approach, the leading
   moves along the tool's approach axis (the first column of the waypoint's rotation, wrist → fingertips),
   and a run that ends it loses its retreat, the trailing moves against that axis (tiny moves count as either);
2. turn: the tool rotates by at least ``TURN_DEG`` over the phase about an axis within 45° of the normal; the
   sign of the rotation about +z, seen facing the part (from outside, looking along −z), gives cw (negative)
   or ccw (positive);
3. press: the phase is shorter than ``MIN_MOVE`` (the fingers went in along their axis and came back out); a
   press-like stroke whose bottom lies more than ``PUSH_DEPTH`` inside the part's mounting plane (z < 0 in the
   part frame) moved the part in with it — a drawer or a door pushed shut — and is a push;
4. otherwise the displacement from the phase's start to where it first gets half its largest excursion (a pull
   held and let back counts; an arc counts by its first half), split into the normal, world-up and sideways
   components, decides: along the normal → pull (out) or push (in); along world up → lift or push_down;
   sideways → slide. On a horizontal face (normal within 30° of up) the normal is up: out → lift, in → push_down.

:data:`SYNTHETIC_KINDS` maps the synthetic generator's motion labels (``dme/data/synthetic/motions.py``) to the
kinds their experts must get; labels whose kind depends on the part's pose or on the reading are mapped to
several kinds (or none). The agreement on the experts: ``python -m dme.motion [N_OBJECTS]``; the tests:
``pytest tests/test_motion.py``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from dme.data.types import Trajectory
from dme.trajectory import transform_inverse

OPEN = 0
TURN_DEG = 30.0  # tool rotation about the normal that makes a turn
TURN_AXIS_COS = float(np.cos(np.radians(45.0)))
MIN_MOVE = 0.01  # m: a contact phase shorter than this is a press
PUSH_DEPTH = 0.05  # m: a press stroke reaching deeper than this behind the mounting plane is a push (a button
# travels millimetres to a couple of centimetres; a drawer pushed shut goes in by as far as it was open)
PRESS_BAND = 0.01  # m: the bottom of a press stroke
PRESS_SPREAD = 0.01  # m: how far a press moves in the face's plane at the bottom of its stroke
TINY = 0.002  # m: a move this short is neither approach nor manipulation
STILL_DEG = 3.0  # the approach keeps the tool's orientation within this
AXIS_COS = 0.98  # a move within ~11° of the tool axis is an approach / retreat move
FIRST_AXIS_COS = 0.85  # the first move of a phase that starts the trajectory: within ~30°
HORIZONTAL_COS = float(np.cos(np.radians(30.0)))

# synthetic motion label → the kinds its expert demonstration may get (first = the nominal one); one kind =
# unambiguous, several = the kind depends on the part's mount or variant, empty = none applies (holding a cup)
SYNTHETIC_KINDS: dict[str, tuple[str, ...]] = {
    "knob_rotate_cw": ("turn_cw",),
    "knob_rotate_ccw": ("turn_ccw",),
    "dial_rotate_cw": ("turn_cw",),
    "dial_rotate_ccw": ("turn_ccw",),
    "button_push": ("press",),
    "button_slide_up": ("slide", "lift"),  # on a front face the cap slides up
    "button_slide_down": ("slide", "push_down"),
    "lever_push_down": ("push_down",),
    "lever_pull_up": ("lift",),
    "lever_lift_up": ("lift",),
    "lever_push_left": ("slide",),
    "lever_push_right": ("slide",),
    "lever_slide_down": ("push_down", "slide"),
    "handle_pull_open": ("pull",),
    "handle_pull_down": ("pull", "push_down"),  # a door hinged below: out and down
    "handle_lift": ("lift", "pull"),
    "handle_press_down": ("push_down", "press", "push"),  # pressed and released
    "bar_push": ("push", "press"),  # pushed and released
    "bar_pull": ("pull",),
    "nozzle_hold_below": (),
    "nozzle_hold_front": (),
    "nozzle_pull_down": ("pull", "push_down"),
    "nozzle_swing_aside": ("slide", "turn_cw", "turn_ccw"),
    "switch_flip_up": ("lift", "press"),  # a rocker is pressed, a toggle flipped
    "switch_flip_down": ("push_down", "press"),
}


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else v


def contact_phase(traj: Trajectory) -> tuple[int, int]:
    """(first, last) waypoint index of the contact phase of a part-frame trajectory (see the module docstring)."""
    g = np.asarray(traj.gripper)
    n = len(g)
    engaged = g != OPEN
    if not engaged.any():  # never closes: the whole trajectory, approach and retreat stripped
        start, end = 0, n - 1
    else:
        runs: list[tuple[int, int]] = []
        i = 0
        while i < n:
            if engaged[i]:
                j = i
                while j + 1 < n and engaged[j + 1]:
                    j += 1
                runs.append((i, j))
                i = j + 1
            else:
                i += 1
        start, end = max(runs, key=lambda r: (r[1] - r[0], -r[0]))
    P = traj.positions
    rot = Rotation.from_quat(traj.orientations)
    axis = rot.as_matrix()[:, :, 0]  # approach axis (wrist → fingertips) per waypoint
    first = start
    if start == 0 or not engaged.any():  # the approach: at the starting orientation, along its axis
        while start < end:
            d = P[start + 1] - P[start]
            turned = np.degrees((rot[start + 1] * rot[first].inv()).magnitude()) > STILL_DEG
            cos = FIRST_AXIS_COS if start == first else AXIS_COS  # the first move comes from afar
            if not turned and (np.linalg.norm(d) < TINY or float(_unit(d) @ axis[first]) > cos):
                start += 1
            else:
                break
    if end == n - 1 or not engaged.any():  # the retreat: back along the current or the approach axis
        while end > start:
            d = P[end] - P[end - 1]
            back = max(float(_unit(d) @ -axis[end - 1]), float(_unit(d) @ -axis[first]))
            if np.linalg.norm(d) < TINY or back > AXIS_COS:
                end -= 1
            else:
                break
    return start, end


def _pressed(traj: Trajectory) -> float | None:
    """The bottom (part-frame z) of the stroke when the trajectory goes in along the normal and back out without a
    grasp, else None: closed from the start, and the waypoints within
    ``PRESS_BAND`` of the deepest one (the bottom of the stroke) stay within ``PRESS_SPREAD`` of it in the face's
    plane, the path comes down into them along the normal, the tool has not turned on the way, and the path goes up
    again (or lets go); robust to the pose noise
    of crowd demos, which breaks the approach stripping of :func:`contact_phase`."""
    g = np.asarray(traj.gripper)
    engaged = g != OPEN
    if not engaged[0]:
        return None
    end = int(np.argmin(engaged)) - 1 if not engaged.all() else len(g) - 1  # the first engaged run: 0..end
    P = traj.positions[: end + 1]
    z = P[:, 2]
    j = int(np.argmin(z))
    band = np.nonzero(z <= z[j] + PRESS_BAND)[0]
    if band[0] == 0 or (band[-1] == len(z) - 1 and end == len(g) - 1):
        return None  # starts or ends at the bottom: no way in or no way back out
    spread = float(np.max(np.linalg.norm(P[band, :2] - P[j, :2], axis=1)))
    into = P[band[0]] - P[band[0] - 1]  # the stroke reaches the bottom along the normal, not sideways (an arc)
    R = Rotation.from_quat(traj.orientations[: band[-1] + 1])
    turned = float(np.degrees((R * R[0].inv()).magnitude().max()))  # a lever pushed down rotates, a button not
    pressed = spread < PRESS_SPREAD and -into[2] >= float(np.linalg.norm(into[:2])) and turned < TURN_DEG
    return float(z[j]) if pressed else None


def phase_turn(traj: Trajectory, i0: int, i1: int) -> float | None:
    """The z component (radians, part frame; negative: clockwise seen from outside) of the tool's largest rotation
    since waypoint ``i0`` within ``i0..i1``, when that rotation is a turn — at least ``TURN_DEG`` about an axis within
    45° of the normal (step 2 of the module docstring); None otherwise."""
    R = Rotation.from_quat(traj.orientations[i0 : i1 + 1])
    rots = (R * R[0].inv()).as_rotvec()  # rotation since the phase started, part frame
    angles = np.linalg.norm(rots, axis=1)
    j = int(np.argmax(angles))
    if np.degrees(angles[j]) >= TURN_DEG and abs(rots[j, 2]) / angles[j] >= TURN_AXIS_COS:
        return float(rots[j, 2])
    return None


def motion_kind(
    trajectory: Trajectory, part_frame: np.ndarray, up: Sequence[float] | np.ndarray = (0.0, 0.0, 1.0)
) -> str:
    """The motion kind (one of :data:`MOTION_KINDS`) of a scene-frame trajectory on the part with frame
    ``part_frame`` (``T_scene_part``, 4×4) in a scene whose up axis is ``up``."""
    T = np.asarray(part_frame, np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"motion_kind: part_frame has shape {T.shape}, expected 4×4")
    u_scene = np.asarray(up, np.float64).reshape(-1)
    if u_scene.shape != (3,) or np.linalg.norm(u_scene) < 1e-9:
        raise ValueError(f"motion_kind: up must be a non-zero 3-vector, got {up!r}")
    traj = transform_inverse(trajectory, T)
    u = _unit(T[:3, :3].T @ u_scene)  # world up in the part frame
    bottom = _pressed(traj)
    if bottom is not None:
        return "push" if bottom < -PUSH_DEPTH else "press"
    i0, i1 = contact_phase(traj)
    turned = phase_turn(traj, i0, i1)
    if turned is not None:
        return "turn_cw" if turned < 0 else "turn_ccw"
    P = traj.positions[i0 : i1 + 1]
    reach = np.linalg.norm(P - P[0], axis=1)
    if float(reach.max()) < MIN_MOVE:
        return "press"
    # the way out to half the largest excursion: a pull held and let back counts, and an arc (a door on its
    # hinge, a lever about its pivot) counts by its first half, before it curls sideways
    d = P[int(np.argmax(reach >= 0.5 * reach.max()))] - P[0]
    z = np.array([0.0, 0.0, 1.0])
    if abs(float(u @ z)) >= HORIZONTAL_COS:  # a horizontal face: the normal is (anti-)up
        along = float(d @ z) * np.sign(float(u @ z))
        side = float(np.linalg.norm(d - (d @ z) * z))
        if side > abs(along):
            return "slide"
        return "lift" if along > 0 else "push_down"
    up_in_plane = _unit(u - (u @ z) * z)
    sideways = np.cross(z, up_in_plane)
    comps = {"normal": float(d @ z), "up": float(d @ up_in_plane), "side": float(d @ sideways)}
    main = max(comps, key=lambda k: abs(comps[k]))
    if main == "normal":
        return "pull" if comps["normal"] > 0 else "push"
    if main == "up":
        return "lift" if comps["up"] > 0 else "push_down"
    return "slide"


def synthetic_agreement(n_objects: int = 115, normalized: bool = False) -> dict[str, dict[str, int]]:
    """Per synthetic motion label: how many expert demos get one of its kinds (``hit``) of how many (``n``) —
    the generator's first ``n_objects`` objects, raw keyframes or the 15 normalised waypoints the library serves."""
    from dme.data.synthetic import SyntheticConfig, generate
    from dme.trajectory import interpolate, normalize_length, transform

    ds = generate(SyntheticConfig(n_objects=n_objects, points_per_scene=2000))
    pairs = {p.pair_id: p for p in ds.pairs}
    out: dict[str, dict[str, int]] = {}
    for d in ds.demos:
        p = pairs[d.pair_id]
        if not d.expert or p.part is None or p.motion is None:
            continue
        t = normalize_length(interpolate(d.trajectory)) if normalized else d.trajectory
        T = p.part.frame
        kind = motion_kind(transform(t, T), T)
        row = out.setdefault(p.motion, {"n": 0, "hit": 0})
        row["n"] += 1
        row["hit"] += int(kind in SYNTHETIC_KINDS[p.motion])
        row[kind] = row.get(kind, 0) + 1
    return dict(sorted(out.items()))


def main(argv: Sequence[str] | None = None) -> int:
    """Print the classifier's agreement with the synthetic experts' labels (``python -m dme.motion [N]``)."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    n = int(args[0]) if args else 115
    for normalized in (False, True):
        rows = synthetic_agreement(n, normalized)
        print(f"synthetic experts, {n} objects, {'15 normalised waypoints' if normalized else 'raw keyframes'}:")
        for group, keep in (("unambiguous", 1), ("ambiguous", 2)):
            sel = {
                m: r for m, r in rows.items() if (len(SYNTHETIC_KINDS[m]) == 1) == (keep == 1) and SYNTHETIC_KINDS[m]
            }
            n_all, hit = sum(r["n"] for r in sel.values()), sum(r["hit"] for r in sel.values())
            print(f"  {group}: {hit}/{n_all} = {100 * hit / max(n_all, 1):.1f} %")
            for m, r in sel.items():
                got = {k: v for k, v in r.items() if k not in ("n", "hit")}
                print(f"    {m:20s} {r['hit']:3d}/{r['n']:<3d} expected {'|'.join(SYNTHETIC_KINDS[m])}: {got}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
