"""Expert and crowd trajectories in the part frame.

Gripper (tool) orientation: the rotation whose columns are the approach axis (wrist → fingertips), the
finger-closing axis and their cross product, expressed in the part frame, stored as an xyzw quaternion.
Closing axes are canonicalised (a parallel gripper is symmetric under a 180° roll), so the same grasp always
gives the same quaternion.

Each motion label maps to a keyframe builder driven by a parameter dict; the expert uses the pair's nominal
parameters, a crowd demonstration perturbs them (approach distance, tilt, roll, motion amplitude) and then
adds pose noise, skipped and extra waypoints; a share of the crowd is wrong (reverse direction, the motion of
another part of the object, another motion, sloppy).

The household world (``dme.data.synthetic.household``) adds :data:`HOUSEHOLD_MOTIONS` (drawers, hinged doors,
single-lever mixers, swivel spouts, sliding sashes, lifted kettles and pots), built in the same part-frame
conventions. :data:`MOTION_KIND` maps every motion label that acts on its part to one of
``dme.data.scene_set.MOTION_KINDS`` (the two "hold a cup under the nozzle" labels do not act on the part and
have no kind).

    python -c "from dme.data.synthetic.motions import MOTIONS; print(MOTIONS)"
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from dme.data.synthetic.geometry import axis_angle
from dme.data.synthetic.shapes import PartModel
from dme.data.types import Trajectory

OPEN, CLOSED, HOLDING = 0, 1, 2
Key = tuple[int, np.ndarray, np.ndarray]  # gripper, position (3,), tool rotation (3,3)
_REF = np.array([1.0, 0.7, 0.4])  # canonical side for closing axes

MOTIONS = (
    "knob_rotate_cw",
    "knob_rotate_ccw",
    "dial_rotate_cw",
    "dial_rotate_ccw",
    "button_push",
    "button_slide_up",
    "button_slide_down",
    "lever_push_down",
    "lever_pull_up",
    "lever_lift_up",
    "lever_push_left",
    "lever_push_right",
    "lever_slide_down",
    "handle_pull_open",
    "handle_pull_down",
    "handle_lift",
    "handle_press_down",
    "bar_push",
    "bar_pull",
    "nozzle_hold_below",
    "nozzle_hold_front",
    "nozzle_pull_down",
    "nozzle_swing_aside",
    "switch_flip_up",
    "switch_flip_down",
)
HOUSEHOLD_MOTIONS = (
    "drawer_pull_open",
    "drawer_push_closed",
    "door_pull_open",
    "door_push_closed",
    "mixer_lift",
    "mixer_push_down",
    "mixer_turn_left",
    "mixer_turn_right",
    "spout_swing_left",
    "spout_swing_right",
    "sash_slide_left",
    "sash_slide_right",
    "sash_slide_up",
    "handle_lift_object",
)
# What each motion does to its part, as one of dme.data.scene_set.MOTION_KINDS (seen facing the part; a lever
# pointing at the user, turned to the user's left, turns clockwise seen from above)
MOTION_KIND: dict[str, str] = {
    "knob_rotate_cw": "turn_cw",
    "knob_rotate_ccw": "turn_ccw",
    "dial_rotate_cw": "turn_cw",
    "dial_rotate_ccw": "turn_ccw",
    "button_push": "press",
    "button_slide_up": "slide",
    "button_slide_down": "slide",
    "lever_push_down": "push_down",
    "lever_pull_up": "lift",
    "lever_lift_up": "lift",
    "lever_push_left": "slide",
    "lever_push_right": "slide",
    "lever_slide_down": "push_down",
    "handle_pull_open": "pull",
    "handle_pull_down": "pull",
    "handle_lift": "lift",
    "handle_press_down": "push_down",
    "bar_push": "push",
    "bar_pull": "pull",
    "nozzle_pull_down": "pull",
    "nozzle_swing_aside": "slide",
    "switch_flip_up": "lift",
    "switch_flip_down": "push_down",
    "drawer_pull_open": "pull",
    "drawer_push_closed": "push",
    "door_pull_open": "pull",
    "door_push_closed": "push",
    "mixer_lift": "lift",
    "mixer_push_down": "push_down",
    "mixer_turn_left": "turn_cw",
    "mixer_turn_right": "turn_ccw",
    "spout_swing_left": "slide",
    "spout_swing_right": "slide",
    "sash_slide_left": "slide",
    "sash_slide_right": "slide",
    "sash_slide_up": "slide",
    "handle_lift_object": "lift",
}
REVERSE = {
    "drawer_pull_open": "drawer_push_closed",
    "drawer_push_closed": "drawer_pull_open",
    "door_pull_open": "door_push_closed",
    "door_push_closed": "door_pull_open",
    "mixer_lift": "mixer_push_down",
    "mixer_push_down": "mixer_lift",
    "mixer_turn_left": "mixer_turn_right",
    "mixer_turn_right": "mixer_turn_left",
    "spout_swing_left": "spout_swing_right",
    "spout_swing_right": "spout_swing_left",
    "sash_slide_left": "sash_slide_right",
    "sash_slide_right": "sash_slide_left",
    "knob_rotate_cw": "knob_rotate_ccw",
    "knob_rotate_ccw": "knob_rotate_cw",
    "button_slide_up": "button_slide_down",
    "button_slide_down": "button_slide_up",
    "dial_rotate_cw": "dial_rotate_ccw",
    "dial_rotate_ccw": "dial_rotate_cw",
    "lever_push_down": "lever_pull_up",
    "lever_pull_up": "lever_push_down",
    "lever_lift_up": "lever_push_down",
    "lever_push_left": "lever_push_right",
    "lever_push_right": "lever_push_left",
    "switch_flip_up": "switch_flip_down",
    "switch_flip_down": "switch_flip_up",
    "bar_push": "bar_pull",
    "bar_pull": "bar_push",
    "handle_lift": "handle_press_down",
    "handle_press_down": "handle_lift",
}


BUTTON_P = (0.5, 0.25, 0.25)  # press / slide up / slide down (away from / towards the user on a top face)
NOZZLE_P = (0.5, 0.25, 0.25)  # hold a cup under / pull the sprayer out / swing the spout aside


def motion_of(part: PartModel, rng: np.random.Generator) -> str:
    """The ground-truth motion label of a part (direction drawn where the shape allows both)."""
    c, v = part.category, part.variant
    if c == "knob" and v in ("bar_cw", "bar_ccw"):
        return f"knob_rotate_{v[4:]}"
    if c == "knob" and v == "round":  # a plain round knob may be a push knob: only the words tell
        return ("knob_rotate_cw", "knob_rotate_ccw", "button_push")[int(rng.integers(3))]
    if c in ("knob", "dial"):
        return f"{c}_rotate_{'cw' if rng.random() < 0.5 else 'ccw'}"
    if c == "button":  # a small square or round cap may be a slide switch: only the words tell
        return ("button_push", "button_slide_up", "button_slide_down")[int(rng.choice(3, p=BUTTON_P))]
    if c == "slider":
        return "lever_slide_down"
    if c == "lever":
        if v == "out_mid":  # a lever at rest in the middle goes either way: only the words tell
            return "lever_push_down" if rng.random() < 0.5 else "lever_pull_up"
        return {
            "out_down": "lever_push_down",
            "out_up": "lever_pull_up",
            "top_user_down": "lever_push_down",
            "top_user_up": "lever_lift_up",
            "front_up_side": "lever_push_down",
        }.get(v) or ("lever_push_left" if rng.random() < 0.5 else "lever_push_right")
    if c == "handle":
        return {"pull_door": "handle_pull_open", "pull_down": "handle_pull_down", "lift": "handle_lift"}.get(
            v, "handle_press_down"
        )
    if c == "bar":
        return "bar_push" if v == "push" else "bar_pull"
    if c == "nozzle":  # a spout may be a pull-out sprayer or a swivel spout: only the words tell
        if v != "below":
            return "nozzle_hold_front"
        return ("nozzle_hold_below", "nozzle_pull_down", "nozzle_swing_aside")[int(rng.choice(3, p=NOZZLE_P))]
    if c == "switch":
        return "switch_flip_down" if v.endswith("_up") else "switch_flip_up"
    raise ValueError(c)


# ---- helpers ------------------------------------------------------------------------------------------------


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else v


def _perp(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    return v - np.dot(v, n) * n


def tool(approach: np.ndarray, closing: np.ndarray) -> np.ndarray:
    a = _unit(approach)
    c = _perp(np.asarray(closing, float), a)
    if np.linalg.norm(c) < 1e-6:
        c = _perp(np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0, 0]), a)
    c = _unit(c)
    if np.dot(c, _REF) < 0:
        c = -c
    return np.stack([a, c, np.cross(a, c)], axis=1)


def _tilt_dir(part: PartModel) -> np.ndarray:
    """Direction (⊥ part z) the gripper approaches from: the user's side, or from above on vertical faces."""
    z = np.array([0.0, 0, 1])
    if part.mount in ("front",):
        return _unit(_perp(-part.down, z))
    return _unit(_perp(part.user, z)) if np.linalg.norm(_perp(part.user, z)) > 1e-6 else np.array([0.0, -1, 0])


def _approach(part: PartModel, P: dict[str, float]) -> np.ndarray:
    """Unit approach vector (pointing into the part) tilted by P['tilt'] towards the user/above."""
    z = np.array([0.0, 0, 1])
    t = axis_angle(z, P["tilt_az"]) @ _tilt_dir(part)
    return -_unit(z * np.cos(P["tilt"]) + t * np.sin(P["tilt"]))


def _roll(R: np.ndarray, angle: float) -> np.ndarray:
    return axis_angle(R[:, 0], angle) @ R


def _arc(
    keys: list[Key], g: int, p0: np.ndarray, R0: np.ndarray, pivot: np.ndarray, axis: np.ndarray, angle: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    p, R = p0, R0
    for s in np.linspace(0, 1, n + 1)[1:]:
        Q = axis_angle(axis, angle * s)
        p = pivot + Q @ (p0 - pivot)
        R = Q @ R0
        keys.append((g, p, R))
    return p, R


CATEGORY_APPROACH = {  # (extra tilt, azimuth of the tilt about the face normal), degrees
    "knob": (15.0, 0.0),
    "dial": (12.0, 0.0),
    "button": (-8.0, 0.0),
    "handle": (25.0, 180.0),
    "bar": (20.0, 180.0),
    "switch": (18.0, 90.0),
}


def nominal_params(part: PartModel, motion: str, rng: np.random.Generator) -> dict[str, float]:
    mount_tilt = {"front": 12.0, "top": 25.0, "left": 15.0, "right": 15.0, "under": 0.0}[part.mount]
    # how people come at a part type: knobs and dials from above the face, handles and bars from below (a hand
    # reaching under a grip), switches from the side, buttons nearly straight on
    cat_tilt, cat_az = CATEGORY_APPROACH.get(part.category, (0.0, 0.0))
    if part.mount in ("top", "under"):  # on a horizontal face everyone comes from the user's side
        cat_az = 0.0
    return {
        "tilt_az": np.radians(cat_az + rng.normal(0, 8)),
        "D": rng.uniform(0.08, 0.18),
        "tilt": np.radians(mount_tilt + cat_tilt + rng.uniform(-3, 10)),
        "roll": np.radians(rng.normal(0, 6)),
        "theta": np.radians(rng.uniform(80, 110)),
        "psi": np.radians(rng.uniform(35, 60)),
        "depth": rng.uniform(0.006, 0.015),
        "stroke": rng.uniform(0.03, 0.06),
        "hinge": rng.uniform(0.15, 0.35),
        "hold_h": rng.uniform(0.07, 0.12),
        "hold_n": float(rng.integers(2, 4)),
        "arc_n": float(rng.integers(2, 4)),
        "retreat": rng.uniform(0.06, 0.12),
        "slide_tilt": np.radians(rng.uniform(40, 55)),
    }


def perturb(P: dict[str, float], rng: np.random.Generator, scale: float = 1.0) -> dict[str, float]:
    Q = dict(P)
    for k in ("D", "theta", "psi", "depth", "stroke", "hold_h", "retreat"):
        Q[k] = P[k] * float(np.exp(rng.normal(0, 0.22 * scale)))
    Q["tilt"] = P["tilt"] + np.radians(rng.normal(0, 7 * scale))
    Q["tilt_az"] = P["tilt_az"] + np.radians(rng.normal(0, 10 * scale))
    Q["roll"] = P["roll"] + np.radians(rng.normal(0, 8 * scale))
    Q["slide_tilt"] = P["slide_tilt"] + np.radians(rng.normal(0, 7 * scale))
    Q["hold_n"] = float(np.clip(P["hold_n"] + rng.integers(-1, 2), 1, 4))
    Q["arc_n"] = float(np.clip(P["arc_n"] + rng.integers(-1, 2), 1, 4))
    return Q


# ---- keyframe builders --------------------------------------------------------------------------------------


def _grasp_rotate(part: PartModel, P: dict[str, float], sign: float) -> list[Key]:
    prm = part.params
    g = np.array([0, 0, prm["grasp_z"]])
    a = _approach(part, P)
    ang = prm.get("bar_angle", 0.0)
    closing = np.array([1.0, 0, 0]) if part.variant == "round" else np.array([-np.sin(ang), np.cos(ang), 0])
    R0 = _roll(tool(a, closing), P["roll"])
    keys: list[Key] = [(OPEN, g - a * P["D"], R0), (OPEN, g - a * 0.04, R0), (OPEN, g, R0), (CLOSED, g, R0)]
    p, R = _arc(keys, CLOSED, g, R0, np.zeros(3), np.array([0.0, 0, 1]), sign * P["theta"], int(P["arc_n"]) + 1)
    keys += [(OPEN, p, R), (OPEN, p - R[:, 0] * P["retreat"], R)]
    return keys


def _dial(part: PartModel, P: dict[str, float], sign: float) -> list[Key]:
    prm = part.params
    b, rho = prm["ridge_angle"], prm["ridge_radius"]
    p0 = np.array([rho * np.cos(b), rho * np.sin(b), prm["length"]])
    a = _approach(part, P)
    R0 = _roll(tool(a, np.array([-np.sin(b), np.cos(b), 0])), P["roll"])
    keys: list[Key] = [(OPEN, p0 - a * P["D"], R0), (OPEN, p0, R0), (CLOSED, p0, R0)]
    p, R = _arc(keys, CLOSED, p0, R0, np.zeros(3), np.array([0.0, 0, 1]), sign * P["theta"], int(P["arc_n"]) + 2)
    keys += [(OPEN, p, R), (OPEN, p - R[:, 0] * P["retreat"], R)]
    return keys


def _press(part: PartModel, P: dict[str, float], top_z: float, depth: float, hold: bool = False) -> list[Key]:
    """Press with closed fingers; buttons and bars are pressed with the fingers stacked vertically (y)."""
    p = np.array([0, 0, top_z])
    a = _approach(part, P)
    closing = np.array([0.0, 1, 0]) if part.category in ("button", "bar") else np.array([1.0, 0, 0])
    R = _roll(tool(a, closing), P["roll"])
    keys: list[Key] = [
        (CLOSED, p - a * P["D"], R),
        (CLOSED, p - a * 0.03, R),
        (CLOSED, p, R),
        (CLOSED, p + a * depth, R),
    ]
    if hold:
        keys += [(CLOSED, p + a * depth, R)] * int(P["hold_n"] - 1)
    keys += [(CLOSED, p, R), (CLOSED, p - a * P["retreat"], R)]
    return keys


def _slide(part: PartModel, P: dict[str, float], s_dir: np.ndarray) -> list[Key]:
    """Slide a switch cap sideways with the closed fingertips, the approach tilted into the push direction."""
    top = np.array([0, 0, part.params.get("length", 0.01)])
    z = np.array([0.0, 0, 1])
    s = _unit(_perp(s_dir, z))
    a = _unit(-z * np.cos(P["slide_tilt"]) + s * np.sin(P["slide_tilt"]))
    R = _roll(tool(a, np.cross(s, z)), P["roll"])
    c = top - s * (part.params.get("r", 0.012) + 0.004)
    travel = P["stroke"] * 0.8
    keys: list[Key] = [(CLOSED, c - a * P["D"], R), (CLOSED, c - a * 0.03, R), (CLOSED, c, R)]
    for f in np.linspace(0, 1, int(P["arc_n"]) + 1)[1:]:
        keys.append((CLOSED, c + s * travel * f, R))
    keys.append((CLOSED, c + s * travel - a * P["retreat"], R))
    return keys


def _spout_grasp(part: PartModel, P: dict[str, float], swing: bool) -> list[Key]:
    """Grasp a spout and pull it out along its axis (a pull-out sprayer, grasped from the user's side) or swing
    it aside about its root (a swivel spout, a steam wand, grasped from the user's right and pushed left)."""
    L = part.params["length"]
    z = np.array([0.0, 0, 1])
    user = _perp(part.user, z)
    user = _unit(user if np.linalg.norm(user) > 0.5 else _perp(-part.down, z))  # a spout facing the user: from below
    side = _unit(np.cross(z, user))  # the user's right on an under-mounted spout
    g = np.array([0, 0, L * 0.7])
    a = _unit((-side if swing else -user) + np.array([0, 0, 0.25]))
    R0 = _roll(tool(a, user if swing else side), P["roll"])
    keys: list[Key] = [(OPEN, g - a * P["D"], R0), (OPEN, g - a * 0.04, R0), (OPEN, g, R0), (CLOSED, g, R0)]
    if swing:
        ang = P["psi"] * 1.4
        if (axis_angle(user, ang) @ g) @ a < 0:
            ang = -ang  # push the tip away from the hand
        p, R = _arc(keys, CLOSED, g, R0, np.zeros(3), user, ang, int(P["arc_n"]) + 1)
    else:
        p, R = g, R0
        for f in np.linspace(0, 1, int(P["arc_n"]) + 1)[1:]:
            p = g + z * P["stroke"] * 2.2 * f
            keys.append((CLOSED, p, R))
        keys += [(CLOSED, p, R)] * int(P["hold_n"] - 1)
    keys += [(OPEN, p, R), (OPEN, p - R[:, 0] * P["retreat"], R)]
    return keys


def _lever(part: PartModel, P: dict[str, float], s_dir: np.ndarray, pull: bool) -> list[Key]:
    prm = part.params
    tip = np.array([prm["tip_x"], prm["tip_y"], prm["tip_z"]])
    pivot = np.array([0, 0, 0.012])
    A = _unit(tip - pivot)
    s = _unit(_perp(s_dir, A))
    k = _unit(np.cross(A, s))
    if pull:  # grasp the paddle from its end and pull it along the arc
        a = _unit(-A + 0.3 * np.sin(P["tilt"]) * _tilt_dir(part))
        R0 = _roll(tool(a, s), P["roll"])
        c = tip + A * 0.01
        keys: list[Key] = [(OPEN, c - a * P["D"], R0), (OPEN, c - a * 0.03, R0), (OPEN, c, R0), (CLOSED, c, R0)]
        p, R = _arc(keys, CLOSED, c, R0, pivot, k, P["psi"], int(P["arc_n"]))
        keys += [(OPEN, p, R), (OPEN, p - R[:, 0] * P["retreat"], R)]
        return keys
    a = s
    R0 = _roll(tool(a, A), P["roll"])
    c = tip - s * (prm["thick"] / 2 + 0.01)
    keys = [(CLOSED, c - a * P["D"], R0), (CLOSED, c - a * 0.03, R0), (CLOSED, c, R0)]
    p, R = _arc(keys, CLOSED, c, R0, pivot, k, P["psi"], int(P["arc_n"]))
    keys += [(CLOSED, p - s * P["retreat"], R)]
    return keys


def _slider(part: PartModel, P: dict[str, float]) -> list[Key]:
    prm = part.params
    s = _unit(part.down)
    c = np.array([0, 0, prm["out"] * 0.7]) - s * 0.014
    a = _unit(s + np.array([0, 0, -0.3]))
    R = _roll(tool(a, np.array([1.0, 0, 0])), P["roll"])
    keys: list[Key] = [(CLOSED, c - a * P["D"], R), (CLOSED, c - s * 0.02, R), (CLOSED, c, R)]
    travel = prm["travel"] * P["stroke"] / 0.0375
    for f in np.linspace(0, 1, int(P["arc_n"]) + 1)[1:]:
        keys.append((CLOSED, c + s * travel * f, R))
    end = c + s * travel
    keys += [(OPEN, end, R), (OPEN, end + np.array([0, 0, P["retreat"]]), R)]
    return keys


def _hinged(part: PartModel, P: dict[str, float], hinge: np.ndarray, axis: np.ndarray) -> list[Key]:
    prm = part.params
    g = np.array([0, 0, prm["standoff"]])
    a = _approach(part, P)
    along = np.array([0.0, 1, 0]) if part.variant == "pull_door" else np.array([1.0, 0, 0])
    R0 = _roll(tool(a, np.cross(along, a)), P["roll"])
    keys: list[Key] = [(OPEN, g - a * P["D"], R0), (OPEN, g - a * 0.04, R0), (OPEN, g, R0), (CLOSED, g, R0)]
    ang = P["psi"] * 1.2
    test = hinge + axis_angle(axis, ang) @ (g - hinge)
    if test[2] < g[2]:
        ang = -ang
    p, R = _arc(keys, CLOSED, g, R0, hinge, axis, ang, int(P["arc_n"]) + 1)
    keys += [(OPEN, p, R), (OPEN, p - R[:, 0] * P["retreat"], R)]
    return keys


def _bar_pull(part: PartModel, P: dict[str, float]) -> list[Key]:
    g = np.array([0, 0, part.params["standoff"]])
    a = _approach(part, P)
    R = _roll(tool(a, np.array([0.0, 1, 0])), P["roll"])
    keys: list[Key] = [(OPEN, g - a * P["D"], R), (OPEN, g, R), (CLOSED, g, R)]
    end = g + np.array([0, 0, P["stroke"] * 1.4])
    keys += [(CLOSED, end, R)] * int(P["hold_n"])
    keys += [(CLOSED, g, R), (OPEN, g, R), (OPEN, g - a * P["retreat"], R)]
    return keys


def _hold(part: PartModel, P: dict[str, float], below: bool, rng: np.random.Generator | None) -> list[Key]:
    """Holding a cup under (world down from) the nozzle tip, or in front of (along z from) it."""
    tip = np.array([0, 0, part.params["length"]])
    user, down = _unit(part.user), _unit(part.down)
    if below:
        q = tip + down * P["hold_h"]
        a = -user
        start = q + user * (P["D"] + 0.06) - down * 0.03
        into = q + user * 0.07
        leave = q + user * (P["retreat"] + 0.05) + down * 0.02
    else:
        q = tip + np.array([0, 0, P["hold_h"] * 0.7])
        a = -down
        start = q + down * (P["D"] + 0.04) + np.array([0, 0, 0.05])
        into = q + down * 0.05
        leave = q + down * (P["retreat"] + 0.04)
    right = part.frame[:3, :3].T @ np.array([1.0, 0, 0])
    R = _roll(tool(a, right), P["roll"])
    keys: list[Key] = [(HOLDING, start, R), (HOLDING, into, R), (HOLDING, q, R)]
    for i in range(int(P["hold_n"])):
        jit = np.zeros(3) if rng is None else rng.normal(0, 0.003, 3)
        keys.append((HOLDING, q + jit + down * (0.004 * (i + 1)), R))
    keys.append((HOLDING, leave, R))
    return keys


def _switch(part: PartModel, P: dict[str, float], to_up: bool) -> list[Key]:
    prm = part.params
    z = np.array([0.0, 0, 1])
    dn = _perp(part.down, z)
    s = _unit(-dn if to_up else dn) if np.linalg.norm(dn) > 0.5 else _unit(_perp(part.user, z) * (-1 if to_up else 1))
    a = _approach(part, P)
    R = _roll(tool(a, np.array([1.0, 0, 0])), P["roll"])
    if part.variant.startswith("toggle"):
        tip = np.array([0, prm["tip_y"], prm["tip_z"]])
        c = tip - s * 0.008
        pivot = np.array([0, 0, 0.006])
        A = _unit(tip - pivot)
        keys: list[Key] = [(CLOSED, c - s * 0.04 - a * P["D"], R), (CLOSED, c - s * 0.01 - a * 0.01, R), (CLOSED, c, R)]
        p = c
        for f in np.linspace(0, 1, int(P["arc_n"]) + 1)[1:]:
            Q = axis_angle(np.cross(A, s), 2 * abs(prm["tilt"]) * f)
            p = pivot + Q @ (c - pivot)
            keys.append((CLOSED, p, R))
        keys.append((CLOSED, p - a * P["retreat"], R))
        return keys
    c = s * 0.008 + z * 0.016
    return [
        (CLOSED, c - a * P["D"], R),
        (CLOSED, c - a * 0.02, R),
        (CLOSED, c, R),
        (CLOSED, c + a * 0.006, R),
        (CLOSED, c - a * P["retreat"], R),
    ]


# ---- household keyframe builders (parameters: see dme.data.synthetic.household) ----------------------------


def _vec(prm: dict[str, float], key: str) -> np.ndarray:
    return np.array([prm[key + "x"], prm[key + "y"], prm[key + "z"]])


def _steps(P: dict[str, float], extra: int = 2) -> np.ndarray:
    return np.linspace(0, 1, int(P["arc_n"]) + extra + 1)[1:]


def _grip_across(part: PartModel) -> np.ndarray:
    """Finger-closing axis across a handle bar (part frame): a bar along x is closed on along y and vice versa."""
    b = _vec(part.params, "b") if "bx" in part.params else np.array([1.0, 0, 0])
    return np.cross(np.array([0.0, 0, 1]), b)


def _drawer(part: PartModel, P: dict[str, float], pull: bool) -> list[Key]:
    """Pull: grasp the handle, draw the drawer out along +z to (about) its full travel; push: closed fingers on
    the front above the handle, push it in along -z by its opening."""
    prm = part.params
    z = np.array([0.0, 0, 1])
    g = _vec(prm, "g")
    a = _approach(part, P)
    if pull:
        travel = (prm["travel_max"] - prm["open"]) * float(np.clip(P["stroke"] / 0.045, 0.6, 1.15))
        R = _roll(tool(a, _grip_across(part)), P["roll"])
        keys: list[Key] = [(OPEN, g - a * P["D"], R), (OPEN, g - a * 0.04, R), (OPEN, g, R), (CLOSED, g, R)]
        for f in _steps(P):
            keys.append((CLOSED, g + z * travel * f, R))
        end = g + z * travel
        return [*keys, (OPEN, end, R), (OPEN, end - a * P["retreat"], R)]
    c = np.array([g[0], g[1] + prm["push_dy"], prm["face_z"]])
    a = _approach(part, {**P, "tilt": P["tilt"] + np.radians(12)})  # fingers on the front, from above
    R = _roll(tool(a, np.array([1.0, 0, 0])), P["roll"])
    keys = [(CLOSED, c - a * P["D"], R), (CLOSED, c - a * 0.03, R), (CLOSED, c, R)]
    for f in _steps(P):
        keys.append((CLOSED, c - z * prm["open"] * f, R))
    end = c - z * prm["open"]
    return [*keys, (CLOSED, end - a * P["retreat"], R)]


DOOR_ARC_MAX = 0.4  # metres of handle travel when a household door is pulled open


def _door(part: PartModel, P: dict[str, float], pull: bool) -> list[Key]:
    """Swing a hinged door about its hinge line: pull it open by the handle (to ``theta``, 80–110°, at least
    20° more than it stands), or push it shut (to 0) with closed fingers on its outer face near the free edge."""
    prm = part.params
    h, k = _vec(prm, "h"), _unit(_vec(prm, "k"))
    a0 = prm["angle"]
    Q0 = axis_angle(k, a0)
    turn = np.eye(3) if prm.get("frame_current") else Q0  # a handle's frame already turned with its door
    a = turn @ _approach(part, P)
    if pull:
        g = h + Q0 @ (_vec(prm, "g") - h)
        R0 = _roll(tool(a, turn @ _grip_across(part)), P["roll"])
        keys: list[Key] = [(OPEN, g - a * P["D"], R0), (OPEN, g - a * 0.04, R0), (OPEN, g, R0), (CLOSED, g, R0)]
        target = float(np.clip(P["theta"], a0 + np.radians(20), np.radians(115)))
        # the handle travels at most DOOR_ARC_MAX along its arc (a wide door opened far would take it a metre
        # away: a demo that far from its frame's origin is close to every other under DTW-MT's weighting)
        radius = float(np.linalg.norm((g - h) - ((g - h) @ k) * k))
        target = min(target, a0 + max(DOOR_ARC_MAX / max(radius, 1e-6), np.radians(20)))
        p, R = _arc(keys, CLOSED, g, R0, h, k, target - a0, int(P["arc_n"]) + 3)
        return [*keys, (OPEN, p, R), (OPEN, p - R[:, 0] * P["retreat"], R)]
    c = h + Q0 @ (_vec(prm, "c") - h)
    R0 = _roll(tool(a, turn @ np.array([0.0, 1, 0])), P["roll"])
    keys = [(CLOSED, c - a * P["D"], R0), (CLOSED, c - a * 0.03, R0), (CLOSED, c, R0)]
    p, R = _arc(keys, CLOSED, c, R0, h, k, -a0, int(P["arc_n"]) + 3)
    return [*keys, (CLOSED, p - R[:, 0] * P["retreat"], R)]


def _mixer(part: PartModel, P: dict[str, float], how: str) -> list[Key]:
    """A single-lever mixer on a top face, its lever pointing at the user: grasp the tip and lift it (about the
    pivot's horizontal axis) or swing it left / right (about the face normal), or press the tip down."""
    prm = part.params
    z = np.array([0.0, 0, 1])
    pv, tip = _vec(prm, "p"), _vec(prm, "l")
    A = _unit(tip - pv)
    if how == "down":
        k = _unit(np.cross(A, -z))
        a = _unit(-z - 0.25 * A)
        R = _roll(tool(a, np.array([1.0, 0, 0])), P["roll"])
        c = tip + z * prm["thick"]
        keys: list[Key] = [(CLOSED, c - a * P["D"], R), (CLOSED, c - a * 0.03, R), (CLOSED, c, R)]
        p, R = _arc(keys, CLOSED, c, R, pv, k, P["psi"] * 0.6, int(P["arc_n"]) + 1)
        return [*keys, (CLOSED, p - R[:, 0] * P["retreat"], R)]
    a = _unit(-A + 0.3 * np.sin(P["tilt"]) * z * -1)
    R0 = _roll(tool(a, z), P["roll"])
    keys = [(OPEN, tip - a * P["D"], R0), (OPEN, tip - a * 0.03, R0), (OPEN, tip, R0), (CLOSED, tip, R0)]
    if how == "lift":
        p, R = _arc(keys, CLOSED, tip, R0, pv, _unit(np.cross(A, z)), P["psi"] * 0.6, int(P["arc_n"]) + 1)
    else:  # to the user's left is clockwise seen from above for a lever pointing at the user
        sign = -1.0 if how == "left" else 1.0
        p, R = _arc(keys, CLOSED, tip, R0, pv, z, sign * P["psi"] * 0.9, int(P["arc_n"]) + 2)
    return [*keys, (OPEN, p, R), (OPEN, p - R[:, 0] * P["retreat"], R)]


def _spout(part: PartModel, P: dict[str, float], sign: float) -> list[Key]:
    """Grasp a swivel spout from above near its outlet and swing it about the upright column behind its root
    (``sign`` -1: to the user's left)."""
    prm = part.params
    g = _vec(prm, "g")
    up = _unit(-part.down)
    pivot = np.array([0.0, 0, -prm["swing_r"]])
    a = _unit(-up + 0.2 * np.array([0, 0, -1.0]))
    R0 = _roll(tool(a, np.array([1.0, 0, 0])), P["roll"])
    keys: list[Key] = [(OPEN, g - a * P["D"], R0), (OPEN, g - a * 0.03, R0), (OPEN, g, R0), (CLOSED, g, R0)]
    p, R = _arc(keys, CLOSED, g, R0, pivot, up, sign * P["psi"] * 1.1, int(P["arc_n"]) + 2)
    return [*keys, (OPEN, p, R), (OPEN, p + up * P["retreat"], R)]


def _sash(part: PartModel, P: dict[str, float], direction: np.ndarray) -> list[Key]:
    """Grasp a sash's (or sliding door's) handle and slide it in its plane along ``direction``."""
    prm = part.params
    g = _vec(prm, "g")
    a = _approach(part, P)
    R = _roll(tool(a, _grip_across(part)), P["roll"])
    travel = prm["travel"] * float(np.clip(P["stroke"] / 0.045, 0.7, 1.2))
    keys: list[Key] = [(OPEN, g - a * P["D"], R), (OPEN, g - a * 0.04, R), (OPEN, g, R), (CLOSED, g, R)]
    for f in _steps(P):
        keys.append((CLOSED, g + direction * travel * f, R))
    end = g + direction * travel
    return [*keys, (OPEN, end, R), (OPEN, end - a * P["retreat"], R)]


def _lift_object(part: PartModel, P: dict[str, float]) -> list[Key]:
    """Grasp a kettle's or pot's handle (or a lid knob) and lift the whole thing straight up, holding it."""
    prm = part.params
    g = _vec(prm, "g")
    a = _approach(part, P)
    R = _roll(tool(a, _grip_across(part)), P["roll"])
    up = _unit(-part.down)
    h = prm["lift"] * float(np.clip(P["hold_h"] / 0.095, 0.7, 1.3))
    keys: list[Key] = [(OPEN, g - a * P["D"], R), (OPEN, g - a * 0.04, R), (OPEN, g, R), (CLOSED, g, R)]
    for f in _steps(P):
        keys.append((CLOSED, g + up * h * f, R))
    return keys + [(CLOSED, g + up * h, R)] * int(P["hold_n"] - 1)


def household_keyframes(part: PartModel, motion: str, P: dict[str, float]) -> list[Key]:
    x, y = np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    builders: dict[str, Callable[[], list[Key]]] = {
        "drawer_pull_open": lambda: _drawer(part, P, True),
        "drawer_push_closed": lambda: _drawer(part, P, False),
        "door_pull_open": lambda: _door(part, P, True),
        "door_push_closed": lambda: _door(part, P, False),
        "mixer_lift": lambda: _mixer(part, P, "lift"),
        "mixer_push_down": lambda: _mixer(part, P, "down"),
        "mixer_turn_left": lambda: _mixer(part, P, "left"),
        "mixer_turn_right": lambda: _mixer(part, P, "right"),
        "spout_swing_left": lambda: _spout(part, P, -1.0),
        "spout_swing_right": lambda: _spout(part, P, 1.0),
        "sash_slide_left": lambda: _sash(part, P, -x),
        "sash_slide_right": lambda: _sash(part, P, x),
        "sash_slide_up": lambda: _sash(part, P, y),
        "handle_lift_object": lambda: _lift_object(part, P),
    }
    return builders[motion]()


HOUSEHOLD_NEEDS = {  # the part parameter each household motion needs
    "drawer": "travel_max",
    "door": "k" + "x",
    "mixer": "lx",
    "spout": "swing_r",
    "sash": "travel",
    "handle_lift_object": "lift",
}


def _household_feasible(part: PartModel, motion: str) -> bool:
    key = HOUSEHOLD_NEEDS.get(motion) or HOUSEHOLD_NEEDS.get(motion.split("_")[0], "")
    return key in part.params


def keyframes(part: PartModel, motion: str, P: dict[str, float], rng: np.random.Generator | None = None) -> list[Key]:
    if motion in HOUSEHOLD_MOTIONS:
        return household_keyframes(part, motion, P)
    prm = part.params
    z = np.array([0.0, 0, 1])
    right = part.frame[:3, :3].T @ np.array([1.0, 0, 0])
    builders: dict[str, Callable[[], list[Key]]] = {
        "knob_rotate_cw": lambda: _grasp_rotate(part, P, -1.0),
        "knob_rotate_ccw": lambda: _grasp_rotate(part, P, 1.0),
        "dial_rotate_cw": lambda: _dial(part, P, -1.0),
        "dial_rotate_ccw": lambda: _dial(part, P, 1.0),
        "button_push": lambda: _press(part, P, prm.get("length", 0.01), P["depth"]),
        "button_slide_up": lambda: _slide(part, P, -part.down if abs(part.down[2]) < 0.9 else -part.user),
        "button_slide_down": lambda: _slide(part, P, part.down if abs(part.down[2]) < 0.9 else part.user),
        "lever_push_down": lambda: _lever(part, P, part.down, False),
        "lever_pull_up": lambda: _lever(part, P, -part.down, True),
        "lever_lift_up": lambda: _lever(part, P, -part.down, True),
        "lever_push_left": lambda: _lever(part, P, -right, False),
        "lever_push_right": lambda: _lever(part, P, right, False),
        "lever_slide_down": lambda: _slider(part, P),
        "handle_pull_open": lambda: _hinged(part, P, np.array([-P["hinge"], 0, 0]), np.array([0.0, 1, 0])),
        "handle_pull_down": lambda: _hinged(part, P, np.array([0, -P["hinge"], 0]), np.array([1.0, 0, 0])),
        "handle_lift": lambda: _hinged(part, P, np.array([0, P["hinge"], 0]), np.array([1.0, 0, 0])),
        "handle_press_down": lambda: _press(part, P, prm.get("standoff", 0.03) + 0.01, P["stroke"], hold=True),
        "bar_push": lambda: _press(part, P, prm.get("standoff", 0.02), P["stroke"] * 0.7, hold=True),
        "bar_pull": lambda: _bar_pull(part, P),
        "nozzle_hold_below": lambda: _hold(part, P, True, rng),
        "nozzle_hold_front": lambda: _hold(part, P, False, rng),
        "nozzle_pull_down": lambda: _spout_grasp(part, P, False),
        "nozzle_swing_aside": lambda: _spout_grasp(part, P, True),
        "switch_flip_up": lambda: _switch(part, P, True),
        "switch_flip_down": lambda: _switch(part, P, False),
    }
    del z
    return builders[motion]()


def _needed_params(part: PartModel, motion: str) -> bool:
    """Whether ``motion`` can be built on ``part`` (it needs that part type's shape parameters)."""
    need = {
        "knob": ("grasp_z",),
        "dial": ("ridge_angle",),
        "lever": ("tip_x",),
        "handle": ("standoff",),
        "bar": ("standoff",),
        "nozzle": ("length",),
        "switch": ("tip_y",),
    }
    if motion in HOUSEHOLD_MOTIONS:
        return _household_feasible(part, motion)
    fam = motion.split("_")[0]
    if motion == "lever_slide_down":
        return "out" in part.params
    if motion in ("handle_press_down", "bar_push", "button_push", "button_slide_up", "button_slide_down"):
        return True
    if motion.startswith("handle"):
        return "standoff" in part.params and part.category == "handle"
    return all(k in part.params for k in need.get(fam, ()))


def to_trajectory(keys: list[Key]) -> Trajectory:
    g = np.array([k[0] for k in keys], np.int8)
    p = np.stack([k[1] for k in keys])
    q = Rotation.from_matrix(np.stack([k[2] for k in keys])).as_quat()
    q = q * np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return Trajectory(g, p, q)


def expert_trajectory(part: PartModel, motion: str, P: dict[str, float]) -> Trajectory:
    return to_trajectory(keyframes(part, motion, P))


# ---- crowd --------------------------------------------------------------------------------------------------


def _noisy(keys: list[Key], rng: np.random.Generator, scale: float) -> list[Key]:
    off = rng.normal(0, 0.012 * scale, 3)
    rot_off = Rotation.from_rotvec(rng.normal(0, np.radians(7.0 * scale), 3)).as_matrix()
    out: list[Key] = []
    n = len(keys)
    for i, (g, p, R) in enumerate(keys):
        interior = 0 < i < n - 1
        if interior and rng.random() < 0.12 and n > 5:
            continue  # skipped waypoint
        far = min(np.linalg.norm(p) / 0.1, 2.0)
        p2 = p + off + rng.normal(0, 0.0065 * scale * (0.5 + far), 3)
        R2 = Rotation.from_rotvec(rng.normal(0, np.radians(4.0 * scale), 3)).as_matrix() @ rot_off @ R
        out.append((g, p2, R2))
        if i < n - 1 and rng.random() < 0.12:  # an extra waypoint on the way to the next one
            _, p1, _ = keys[i + 1]
            mid = (p + p1) / 2 + off + rng.normal(0, 0.006 * scale, 3)
            out.append((g, mid, R2))
    return out


WRONG_KINDS = ("reverse", "other_part", "other_motion", "sloppy")


def crowd_trajectory(
    part: PartModel,
    motion: str,
    P: dict[str, float],
    rng: np.random.Generator,
    wrong: str | None = None,
    other: tuple[PartModel, str, dict[str, float]] | None = None,
) -> Trajectory:
    """One crowd demonstration; ``wrong`` selects an error mode (see :data:`WRONG_KINDS`)."""
    Q = perturb(P, rng)
    scale = 1.0
    m = motion
    if wrong == "reverse":
        m = REVERSE.get(motion, motion)
        if m == motion:
            wrong = "other_motion"
    if wrong == "other_motion":
        pool = MOTIONS + (HOUSEHOLD_MOTIONS if part.params.get("household") else ())
        options = [x for x in pool if x != motion and _needed_params(part, x)]
        m = options[int(rng.integers(len(options)))] if options else motion
    if wrong == "sloppy":
        scale = 3.0
        Q = perturb(P, rng, 2.5)
    if wrong == "other_part" and other is not None:
        o_part, o_motion, o_P = other
        keys = keyframes(o_part, o_motion, perturb(o_P, rng), rng)
        T = np.linalg.inv(part.frame) @ o_part.frame
        keys = [(g, T[:3, :3] @ p + T[:3, 3], T[:3, :3] @ R) for g, p, R in keys]
    else:
        keys = keyframes(part, m, Q, rng)
    if rng.random() < 0.15 and keys[-1][0] == OPEN and len(keys) > 4:
        keys = keys[:-2]  # stopped before letting go
    elif rng.random() < 0.1 and keys[0][0] == OPEN:
        keys = [(CLOSED if g == OPEN else g, p, R) for g, p, R in keys]  # never opened the gripper
    return to_trajectory(_noisy(keys, rng, scale))
