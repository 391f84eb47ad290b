"""Appliance models: a body (boxes/cylinders), background planes and 1–4 parts on mounting faces.

Part frame (``T_scene_part``, see the package docstring): origin at the mounting point on the body surface,
z = outward normal of the mounting face, x = the face's horizontal axis (front face: the user's right; top
face: the user's right; right side: away from the user; left side: towards the user; underside: the user's
right), y = z × x (up on vertical faces, away from the user on the top face, towards the user underneath).
The part's own in-plane orientation (a knob's bar, a handle's direction) is *not* absorbed into the frame,
so it shows in both the point cloud and the trajectory.

    python -c "from dme.data.synthetic.shapes import KINDS; print(sorted(KINDS))"
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dme.data.synthetic.geometry import Primitive, box, cylinder, frame_with_z, pose, rot_z

UP = np.array([0.0, 0.0, 1.0])
TOWARD_USER = np.array([0.0, -1.0, 0.0])


@dataclass(frozen=True)
class Face:
    name: str  # front, top, left, right, under
    center: np.ndarray
    normal: np.ndarray
    x_axis: np.ndarray
    half: tuple[float, float]  # usable half extents along x and y of the face

    @property
    def rotation(self) -> np.ndarray:
        return np.stack([self.x_axis, np.cross(self.normal, self.x_axis), self.normal], axis=1)


@dataclass
class PartModel:
    """One part: category, variant (shape/motion subtype), mount face, frame and its primitives (part frame)."""

    index: int
    category: str
    variant: str
    mount: str
    frame: np.ndarray  # T_scene_part
    prims: list[Primitive]  # in the part frame
    params: dict[str, float] = field(default_factory=dict)
    tag: str = ""  # flavour/brand word ("Coke", "hot water") or ""

    @property
    def down(self) -> np.ndarray:
        """World 'down' in the part frame."""
        return self.frame[:3, :3].T @ -UP

    @property
    def user(self) -> np.ndarray:
        """World 'towards the user' in the part frame."""
        return self.frame[:3, :3].T @ TOWARD_USER

    def world_prims(self) -> list[Primitive]:
        return [Primitive(q.kind, self.frame @ q.pose, q.size, self.index) for q in self.prims]


@dataclass
class ObjectModel:
    object_id: str
    kind: str
    body: list[Primitive]
    background: list[Primitive]
    parts: list[PartModel]
    center: np.ndarray
    extent: np.ndarray  # half extents of the appliance (for framing the sensor)

    def primitives(self) -> list[Primitive]:
        out = list(self.background) + list(self.body)
        for p in self.parts:
            out += p.world_prims()
        return out


def box_faces(center: np.ndarray, half: np.ndarray, margin: float = 0.02) -> dict[str, Face]:
    c, (hx, hy, hz) = np.asarray(center, float), half

    def shrink(a: float, b: float) -> tuple[float, float]:
        m = min(margin, 0.15 * min(a, b))
        return (a - m, b - m)

    return {
        "front": Face(
            "front", c + np.array([0, -hy, 0]), np.array([0, -1.0, 0]), np.array([1.0, 0, 0]), shrink(hx, hz)
        ),
        "top": Face("top", c + np.array([0, 0, hz]), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), shrink(hx, hy)),
        "right": Face("right", c + np.array([hx, 0, 0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), shrink(hy, hz)),
        "left": Face("left", c + np.array([-hx, 0, 0]), np.array([-1.0, 0, 0]), np.array([0, -1.0, 0]), shrink(hy, hz)),
    }


# ---- part shapes (part frame: z out of the mounting face) ---------------------------------------------------


def _knob(rng: np.random.Generator, variant: str) -> tuple[list[Primitive], dict[str, float]]:
    r = rng.uniform(0.014, 0.028) if variant == "round" else rng.uniform(0.022, 0.034)  # bars: stove / tap size
    if variant == "round":
        length = rng.uniform(0.015, 0.03)
        prims = [cylinder([0, 0, 0], [0, 0, 1], r, length, 0)]
        if rng.random() < 0.5:  # skirt
            prims.append(cylinder([0, 0, 0], [0, 0, 1], r * 1.3, 0.005, 0))
        return prims, {"r": r, "length": length, "bar_angle": 0.0, "grasp_z": length * 0.65}
    base = rng.uniform(0.006, 0.012)
    bar_h = rng.uniform(0.015, 0.028)
    base_ang = {"bar_h": 0.0, "bar_v": np.pi / 2, "bar_cw": np.pi / 4, "bar_ccw": -np.pi / 4}[variant]
    ang = base_ang + rng.normal(0, np.radians(3))
    Rb = rot_z(ang)
    prims = [
        cylinder([0, 0, 0], [0, 0, 1], r, base, 0),
        box([0, 0, base + bar_h / 2], (r * 1.05, rng.uniform(0.004, 0.007), bar_h / 2), 0, Rb),
    ]
    return prims, {"r": r, "length": base + bar_h, "bar_angle": float(ang), "grasp_z": base + bar_h * 0.6}


def _dial(rng: np.random.Generator) -> tuple[list[Primitive], dict[str, float]]:
    r = rng.uniform(0.03, 0.05)
    length = rng.uniform(0.01, 0.018)
    beta = rng.uniform(0, 2 * np.pi)
    rho = r * 0.7
    prims = [
        cylinder([0, 0, 0], [0, 0, 1], r, length, 0),
        box([rho * np.cos(beta), rho * np.sin(beta), length + 0.005], (r * 0.3, 0.004, 0.005), 0, rot_z(beta)),
    ]
    return prims, {"r": r, "length": length + 0.01, "ridge_angle": float(beta), "ridge_radius": rho}


def _button(rng: np.random.Generator) -> tuple[list[Primitive], dict[str, float]]:
    length = rng.uniform(0.005, 0.014)
    if rng.random() < 0.6:
        r = rng.uniform(0.009, 0.02)
        prims = [cylinder([0, 0, 0], [0, 0, 1], r, length, 0)]
    else:
        r = rng.uniform(0.009, 0.02)
        prims = [box([0, 0, length / 2], (r, r * rng.uniform(0.6, 1.0), length / 2), 0)]
    return prims, {"r": r, "length": length}


def _lever(rng: np.random.Generator, arm: np.ndarray) -> tuple[list[Primitive], dict[str, float]]:
    """A lever: a pivot block at the face and an arm along ``arm`` (part frame) ending in a paddle."""
    arm = arm / np.linalg.norm(arm)
    length = rng.uniform(0.05, 0.09)
    thick = rng.uniform(0.008, 0.014)
    width = rng.uniform(0.015, 0.03)
    pivot = np.array([0, 0, 0.012])
    R = frame_with_z(arm, np.array([1.0, 0, 0]) if abs(arm[0]) < 0.9 else np.array([0, 1.0, 0]))
    prims = [
        box([0, 0, 0.006], (0.016, 0.016, 0.006), 0),
        box(pivot + arm * length / 2, (thick / 2, thick / 2, length / 2), 0, R),
        box(pivot + arm * (length - 0.012), (width / 2, thick * 0.8, 0.014), 0, R),
    ]
    tip = pivot + arm * (length - 0.012)
    return prims, {"length": length, "thick": thick, "tip_x": tip[0], "tip_y": tip[1], "tip_z": tip[2]}


def _slider(rng: np.random.Generator) -> tuple[list[Primitive], dict[str, float]]:
    """Toaster-style lever: a paddle sticking out of a vertical slot, pushed straight down."""
    out = rng.uniform(0.025, 0.04)
    w = rng.uniform(0.02, 0.035)
    prims = [
        box([0, -0.03, 0.002], (0.006, 0.05, 0.002), 0),
        box([0, 0, out / 2], (w, 0.006, out / 2), 0),
    ]
    return prims, {"out": out, "width": w, "travel": rng.uniform(0.05, 0.08)}


def _bar_with_standoffs(
    rng: np.random.Generator, along: np.ndarray, half_len: float, radius: float, standoff: float
) -> list[Primitive]:
    prims = [cylinder([0, 0, standoff] - along * half_len, along, radius, 2 * half_len, 0)]
    for s in (-1, 1):
        prims.append(cylinder(along * s * half_len * 0.85, [0, 0, 1], radius * 0.8, standoff, 0))
    return prims


def _handle(rng: np.random.Generator, along: np.ndarray) -> tuple[list[Primitive], dict[str, float]]:
    half_len = rng.uniform(0.04, 0.1)
    radius = rng.uniform(0.007, 0.012)
    standoff = rng.uniform(0.025, 0.045)
    return _bar_with_standoffs(rng, along, half_len, radius, standoff), {"half_len": half_len, "standoff": standoff}


def _push_bar(rng: np.random.Generator) -> tuple[list[Primitive], dict[str, float]]:
    half_len = rng.uniform(0.035, 0.07)
    standoff = rng.uniform(0.015, 0.03)
    h = rng.uniform(0.008, 0.018)
    prims = [box([0, 0, standoff + 0.004], (half_len, h, 0.005), 0)]
    for s in (-1, 1):
        prims.append(box([s * half_len * 0.8, 0, standoff / 2], (0.005, 0.005, standoff / 2), 0))
    return prims, {"half_len": half_len, "standoff": standoff + 0.009}


def _nozzle(rng: np.random.Generator, variant: str = "below") -> tuple[list[Primitive], dict[str, float]]:
    """A round spout (pointing down from an overhang) or, facing the user, a wide rectangular dispenser mouth."""
    if variant == "front":
        w, h, length = rng.uniform(0.03, 0.07), rng.uniform(0.008, 0.015), rng.uniform(0.01, 0.025)
        prims = [box([0, 0, length / 2], (w, h, length / 2), 0), box([0, h * 1.6, 0.004], (w * 1.1, 0.004, 0.004), 0)]
        return prims, {"r": w, "length": length}
    r = rng.uniform(0.006, 0.016)
    length = rng.uniform(0.025, 0.055)
    prims = [cylinder([0, 0, 0], [0, 0, 1], r, length, 0)]
    if rng.random() < 0.5:
        prims.append(cylinder([0, 0, 0], [0, 0, 1], r * 1.8, 0.008, 0))
    return prims, {"r": r, "length": length}


def _switch(rng: np.random.Generator, variant: str, state_up: bool) -> tuple[list[Primitive], dict[str, float]]:
    plate = box([0, 0, 0.003], (rng.uniform(0.012, 0.02), rng.uniform(0.018, 0.03), 0.003), 0)
    tilt = np.radians(rng.uniform(20, 30)) * (1 if state_up else -1)
    if variant == "toggle":
        length = rng.uniform(0.015, 0.025)
        axis = np.array([0, np.sin(tilt), np.cos(tilt)])
        prims = [plate, cylinder([0, 0, 0.006], axis, rng.uniform(0.003, 0.005), length, 0)]
        tip = np.array([0, 0, 0.006]) + axis * length
    else:
        h = np.array([0.01, 0.014, 0.004])
        Rr = frame_with_z(np.array([0, -np.sin(tilt * 0.4), np.cos(tilt * 0.4)]), np.array([1.0, 0, 0]))
        prims = [plate, box([0, 0, 0.01], tuple(h), 0, Rr)]
        tip = np.array([0, 0.008 * (1 if state_up else -1), 0.014])
    return prims, {"tilt": float(tilt), "tip_y": tip[1], "tip_z": tip[2]}


# ---- appliance kinds ----------------------------------------------------------------------------------------

# (category, variant, mount, weight) slots per kind; variants drive both shape and motion
_LEVER_FRONT = [("lever", "out_down", "front", 2.0), ("lever", "out_up", "front", 1.0)]
KINDS: dict[str, dict] = {
    "toaster": {
        "body": ((0.12, 0.18), (0.08, 0.11), (0.09, 0.12)),
        "slots": [("slider", "down", "front", 4.0), ("knob", "any", "front", 1.5), ("button", "push", "front", 1.0)],
    },
    "espresso machine": {
        "body": ((0.12, 0.2), (0.12, 0.18), (0.15, 0.22)),
        "slots": [
            ("nozzle", "below", "under", 3.0),
            ("knob", "any", "front", 1.5),
            ("knob", "any", "right", 0.8),
            ("button", "push", "top", 1.0),
            ("button", "push", "front", 1.0),
            ("lever", "top_user_down", "top", 0.8),
            ("switch", "any", "front", 0.8),
        ],
        "overhang": True,
    },
    "soda fountain": {
        "body": ((0.15, 0.25), (0.15, 0.22), (0.2, 0.3)),
        "slots": [
            ("nozzle", "below", "under", 4.0),
            ("lever", "out_down", "front", 1.5),
            ("button", "push", "front", 1.5),
        ],
        "overhang": True,
        "tags": ["Coke", "Sprite", "Diet Pepsi", "root beer", "lemonade", "iced tea", "Fanta"],
    },
    "coffee maker": {
        "body": ((0.1, 0.15), (0.1, 0.15), (0.15, 0.2)),
        "slots": [
            ("switch", "any", "front", 1.5),
            ("button", "push", "front", 1.5),
            ("handle", "lift", "top", 1.0),
            ("nozzle", "below", "under", 2.0),
            ("handle", "press", "top", 1.0),
        ],
        "overhang": True,
    },
    "microwave": {
        "body": ((0.22, 0.3), (0.17, 0.22), (0.13, 0.18)),
        "slots": [
            ("handle", "pull_door", "front", 2.0),
            ("button", "push", "front", 2.0),
            ("dial", "any", "front", 1.5),
        ],
    },
    "water dispenser": {
        "body": ((0.13, 0.18), (0.13, 0.18), (0.25, 0.4)),
        "slots": [
            ("nozzle", "below", "under", 3.5),
            ("lever", "out_down", "front", 1.5),
            ("bar", "push", "front", 1.5),
            ("button", "push", "front", 1.0),
        ],
        "overhang": True,
        "tags": ["hot water", "cold water", "filtered water"],
    },
    "blender": {
        "body": ((0.08, 0.11), (0.08, 0.11), (0.06, 0.09)),
        "slots": [("button", "push", "front", 2.0), ("dial", "any", "front", 1.5), ("switch", "any", "front", 1.0)],
        "jar": True,
    },
    "kettle": {
        "body": ((0.08, 0.1), (0.08, 0.1), (0.1, 0.13)),
        "slots": [("switch", "any", "front", 2.0), ("button", "push", "top", 1.5), ("handle", "lift", "top", 1.5)],
    },
    "rice cooker": {
        "body": ((0.12, 0.15), (0.12, 0.15), (0.1, 0.13)),
        "slots": [("button", "push", "front", 2.0), ("button", "push", "top", 1.5), ("handle", "lift", "top", 1.0)],
    },
    "lamp": {
        "body": ((0.08, 0.12), (0.08, 0.12), (0.03, 0.045)),
        "slots": [
            ("switch", "any", "top", 1.5),
            ("button", "push", "top", 1.5),
            ("knob", "any", "top", 1.5),
            ("switch", "any", "front", 1.0),
            ("knob", "any", "front", 0.5),
        ],
        "pole": True,
    },
    "faucet": {
        "body": ((0.08, 0.14), (0.04, 0.06), (0.05, 0.08)),
        "slots": [
            ("knob", "any", "top", 2.0),
            ("lever", "top_user_up", "top", 1.5),
            ("lever", "top_up_side", "top", 1.0),
            ("nozzle", "below", "under", 1.0),
        ],
        "overhang": True,
        "tags": ["hot", "cold"],
    },
    "soap dispenser": {
        "body": ((0.05, 0.08), (0.04, 0.06), (0.08, 0.12)),
        "slots": [("bar", "push", "front", 2.0), ("button", "push", "front", 1.5), ("nozzle", "front", "front", 0.7)],
        "wall": True,
    },
    "paper towel dispenser": {
        "body": ((0.12, 0.16), (0.06, 0.1), (0.12, 0.16)),
        "slots": [
            ("lever", "out_down", "front", 1.5),
            ("bar", "pull", "front", 1.5),
            ("nozzle", "front", "front", 1.0),
        ],
        "wall": True,
    },
    "light switch": {
        "body": ((0.05, 0.1), (0.005, 0.008), (0.06, 0.09)),
        "slots": [("switch", "any", "front", 3.0), ("dial", "any", "front", 0.6)],
        "wall": True,
    },
    "oven": {
        "body": ((0.25, 0.3), (0.22, 0.28), (0.2, 0.25)),
        "slots": [
            ("handle", "pull_down", "front", 2.0),
            ("knob", "any", "front", 2.5),
            ("button", "push", "front", 1.0),
        ],
    },
    "cereal dispenser": {
        "body": ((0.1, 0.14), (0.08, 0.12), (0.2, 0.28)),
        "slots": [("knob", "any", "front", 2.0), ("nozzle", "below", "under", 2.0), ("lever", "out_up", "front", 0.7)],
        "overhang": True,
        "tags": ["Crispy Rice", "granola", "corn flakes"],
    },
    "door": {
        "body": ((0.25, 0.3), (0.02, 0.025), (0.35, 0.45)),
        "slots": [
            ("lever", "front_up_side", "front", 1.5),
            ("handle", "pull_door", "front", 1.5),
            ("knob", "any", "front", 1.0),
        ],
        "wall": True,
    },
}

# buttons and spouts are everywhere on real appliances but all used alike: keep them to about a sixth each
SLOT_WEIGHT = {"button": 0.4, "nozzle": 0.6}
for _spec in KINDS.values():
    _spec["slots"] = [(c, v, m, w * SLOT_WEIGHT.get(c, 1.0)) for c, v, m, w in _spec["slots"]]

_PARTS_PER_OBJECT = (1, 2, 3, 4)
_PARTS_P = (0.18, 0.36, 0.27, 0.19)


def _part_shape(
    rng: np.random.Generator, category: str, variant: str, mount: str
) -> tuple[str, list[Primitive], dict[str, float]]:
    """Concrete variant name, primitives (part frame) and parameters of one part."""
    if category == "knob":
        # a bar turned off its rest position (45°, a pointer at "off") can only be turned one way back to it
        v = rng.choice(["round", "bar_h", "bar_v", "bar_cw", "bar_ccw"], p=[0.24, 0.18, 0.18, 0.2, 0.2])
        prims, params = _knob(rng, v)
        return str(v), prims, params
    if category == "dial":
        prims, params = _dial(rng)
        return "dial", prims, params
    if category == "button":
        prims, params = _button(rng)
        return "push", prims, params
    if category == "slider":
        prims, params = _slider(rng)
        return "down", prims, params
    if category == "lever":
        arms = {
            "out_down": np.array([0, rng.uniform(0.25, 0.6), 1.0]),  # raised: it goes down
            "out_up": np.array([0, rng.uniform(-0.6, -0.25), 1.0]),  # lowered: it comes up
            "top_user_down": np.array([0, -1.0, rng.uniform(0.2, 0.5)]),
            "top_user_up": np.array([0, -1.0, rng.uniform(0.2, 0.5)]),
            "top_up_side": np.array([0, rng.uniform(-0.3, 0.0), 1.0]),
            "front_up_side": np.array([1.0, 0, rng.uniform(0.15, 0.3)]),
        }
        if variant in ("out_down", "out_up") and rng.random() < 0.5:  # at rest in the middle: either way
            variant, arms["out_mid"] = "out_mid", np.array([0, rng.uniform(-0.08, 0.08), 1.0])
        prims, params = _lever(rng, arms[variant])
        return variant, prims, params
    if category == "handle":
        along = np.array([0, 1.0, 0]) if variant == "pull_door" else np.array([1.0, 0, 0])
        prims, params = _handle(rng, along)
        return variant, prims, params
    if category == "bar":
        prims, params = _push_bar(rng)
        return variant, prims, params
    if category == "nozzle":
        prims, params = _nozzle(rng, variant)
        return variant, prims, params
    if category == "switch":
        v = "toggle" if rng.random() < 0.5 else "rocker"
        state_up = bool(rng.random() < 0.5)
        prims, params = _switch(rng, v, state_up)
        params["state_up"] = float(state_up)
        return f"{v}_{'up' if state_up else 'down'}", prims, params
    raise ValueError(category)


def _part_radius(prims: list[Primitive]) -> float:
    from dme.data.synthetic.geometry import corners

    pts = np.concatenate([corners(p) for p in prims])
    return float(np.max(np.linalg.norm(pts[:, :2], axis=1)))


def make_object(rng: np.random.Generator, object_id: str, kind: str) -> ObjectModel:
    spec = KINDS[kind]
    half = np.array([rng.uniform(*spec["body"][i]) for i in range(3)])
    body_c = np.array([0.0, 0.0, half[2]])
    wall_mounted = bool(spec.get("wall"))
    if wall_mounted:
        body_c[2] = rng.uniform(0.15, 0.35) + half[2]
    body = [box(body_c, tuple(half), -1)]
    faces = box_faces(body_c, half)
    if spec.get("overhang"):
        oh = np.array([half[0] * rng.uniform(0.6, 0.95), rng.uniform(0.04, 0.07), rng.uniform(0.02, 0.035)])
        oc = body_c + np.array([0, -half[1] - oh[1], half[2] * rng.uniform(0.3, 0.7)])
        if oc[2] - oh[2] < 0.13:
            oc[2] = 0.13 + oh[2]
        body.append(box(oc, tuple(oh), -1))
        faces["under"] = Face(
            "under",
            oc + np.array([0, 0, -oh[2]]),
            np.array([0, 0, -1.0]),
            np.array([1.0, 0, 0]),
            (oh[0] - 0.02, oh[1] - 0.015),
        )
        if rng.random() < 0.6:  # drip tray
            body.append(box(body_c + np.array([0, -half[1] - oh[1], -half[2] + 0.01]), (oh[0], oh[1], 0.01), -1))
    if spec.get("jar"):
        body.append(
            cylinder(body_c + np.array([0, 0, half[2]]), UP, min(half[0], half[1]) * 0.8, rng.uniform(0.15, 0.22), -1)
        )
    if spec.get("pole"):
        body.append(cylinder(body_c + np.array([0.0, half[1] * 0.6, half[2]]), UP, 0.01, rng.uniform(0.25, 0.4), -1))
        faces["top"] = Face(
            "top",
            faces["top"].center + np.array([0, -half[1] * 0.3, 0]),
            UP,
            np.array([1.0, 0, 0]),
            (half[0] * 0.6, half[1] * 0.3),
        )
    n_parts = int(rng.choice(_PARTS_PER_OBJECT, p=_PARTS_P))
    slots = spec["slots"]
    w = np.array([s[3] for s in slots], float)
    parts: list[PartModel] = []
    placed: dict[str, list[tuple[float, float, float]]] = {}
    tags = list(spec.get("tags", []))
    rng.shuffle(tags)
    # soda fountains, water dispensers: nozzles come with a lever/button above them
    for _n in range(n_parts):
        _place_one(rng, slots, w, faces, placed, parts, tags)
    if not parts:  # always at least one part: a button on the front
        prims, params = _button(rng)
        f = faces["front"]
        parts.append(PartModel(0, "button", "push", "front", pose(f.rotation, f.center), prims, params))
    background: list[Primitive] = []
    back_y = half[1] + (0.0 if wall_mounted else rng.uniform(0.05, 0.4))
    if wall_mounted or rng.random() < 0.75:
        background.append(box([0, back_y + 0.01, 0.6], (1.2, 0.01, 0.9), -2))
    if not wall_mounted or rng.random() < 0.5:
        background.append(box([0, 0.1, -0.015], (1.0, 0.7, 0.015), -2))
    allp = body + [q for p in parts for q in p.world_prims()]
    from dme.data.synthetic.geometry import corners

    pts = np.concatenate([corners(p) for p in allp])
    lo, hi = pts.min(0), pts.max(0)
    return ObjectModel(object_id, kind, body, background, parts, (lo + hi) / 2, (hi - lo) / 2)


def _place_one(
    rng: np.random.Generator,
    slots: list,
    w: np.ndarray,
    faces: dict[str, Face],
    placed: dict[str, list[tuple[float, float, float]]],
    parts: list[PartModel],
    tags: list[str],
) -> None:
    """Place one part from a randomly drawn slot (a few slots and positions are tried)."""
    for _slot_try in range(4):
        s = slots[int(rng.choice(len(slots), p=w / w.sum()))]
        category, variant, mount = s[0], s[1], s[2]
        face = faces.get(mount, faces["front"])
        for _attempt in range(25):
            v_name, prims, params = _part_shape(rng, category, variant, mount)
            rad = _part_radius(prims) + 0.008
            hu, hv = face.half
            if rad > hu or rad > hv * 1.6:
                continue
            u = rng.uniform(-hu + rad, hu - rad)
            v = rng.uniform(-max(hv - rad, 0.0), max(hv - rad, 0.0))
            if category in ("lever", "slider", "handle") and mount == "front" and v_name not in ("pull_door",):
                v = rng.uniform(0.0, max(hv - rad, 0.0))  # levers sit in the upper half
            if any(np.hypot(u - a, v - b) < rad + r2 for a, b, r2 in placed.get(face.name, [])):
                continue
            placed.setdefault(face.name, []).append((u, v, rad))
            R = face.rotation
            origin = face.center + R[:, 0] * u + R[:, 1] * v
            tag = tags.pop() if tags and category in ("nozzle", "lever", "button", "knob") else ""
            parts.append(PartModel(len(parts), category, v_name, face.name, pose(R, origin), prims, params, tag))
            return


def random_kind(rng: np.random.Generator) -> str:
    names = sorted(KINDS)
    return names[int(rng.integers(len(names)))]


__all__ = ["KINDS", "Face", "ObjectModel", "PartModel", "make_object", "random_kind", "rot_z"]
