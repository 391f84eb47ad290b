"""The household world: kitchen and home furniture and appliances at their true size, seen by a RealSense-like view.

    from dme.data.synthetic import SyntheticConfig, generate
    ds = generate(SyntheticConfig(world="household"))          # or dme.data.load_dataset("household")
    python -c "from dme.data.synthetic.household import HOUSEHOLD_KINDS; print(sorted(HOUSEHOLD_KINDS))"

Objects (``HOUSEHOLD_KINDS``): kitchen base and wall cabinets, chests of drawers, small table-top drawer units,
fridges, range cookers and hobs, microwave ovens, safes, dishwashers, kitchen mixer taps and two-handle basin
taps, sliding windows, wardrobes with sliding doors, wall switch plates, kettles and cooking pots. A share
(``SyntheticConfig.old_share``) of the objects are the Robobarista-like appliances of ``shapes.KINDS`` (those
this world does not model better), so the old part kinds stay in the training distribution.

New part kinds, each with its primitives, mount face, articulation state and motions (``motions.MOTION_KIND``):

* ``drawer``: a front panel, proud of the carcass (overlay) or flush in a face frame with a 3 mm gap (inset),
  with a bar or knob ``handle`` (a part of its own, as in the scene benchmark's labels); closed / half-open / open
  (the drawer box shows when open); pull or push.
* ``door``: a 0.2–0.8 m panel hinged left, right or at the bottom, with a vertical or horizontal bar (or a knob);
  closed / ajar / open; pulled open about the hinge or pushed shut.
* stove ``knob`` rows, ``dial``, small ``button`` (2–6 mm proud) on fronts and tops; ``mixer`` levers (lift, push
  down, turn left / right), ``tap`` heads (turn), swivel ``spout``; sliding ``window`` sashes and ``sliding door``
  panels (slide left / right / up); wall ``switch`` (rocker / toggle); kettle and pot ``carry handle`` and
  ``lid knob`` (lift).

Frames follow the package docstring: a part's frame sits on its mounting face at its *closed* position (z = the
outward normal, x = the face's horizontal axis); a slid sash shows displaced in that frame, so the trajectory
(from the current state) and the points agree. A drawer or door, and its handle (a part of its own), are framed
on the panel's front at the handle where it is now (z = the panel's current normal), with the panel's motion in
that frame: their demos start at the frame's origin as Robobarista's do (a demo that stays far from its frame's
origin is close to every other under DTW-MT's distance weighting). Their closed centre (``position_of``) orders
the spatial words.

Scene frame: x to the user's right, y away from the user, z up; floor-standing units stand on z = 0, table-top
ones on a counter or table whose top is ``support`` (background). The sensor is :data:`sensor.REALSENSE`:
0.6–1.2 m in front of the object, 0.15–0.25 m to the side, above the supporting surface, looking at the parts.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from dme.data.synthetic.geometry import Primitive, axis_angle, box, corners, cylinder, pose, transform_primitive
from dme.data.synthetic.sensor import REALSENSE, SensorConfig, View, render
from dme.data.synthetic.shapes import KINDS as OLD_KINDS
from dme.data.synthetic.shapes import ObjectModel, PartModel, _dial, _knob, _switch, make_object

# Faces: rotation columns (x, y, z = outward normal) in the scene frame
R_FRONT = np.stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]], axis=1)
R_TOP = np.eye(3)
R_RIGHT = np.stack([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]], axis=1)
R_LEFT = np.stack([[0, -1.0, 0], [0, 0, 1.0], [-1.0, 0, 0]], axis=1)
OLD_EXCLUDED = ("microwave", "oven", "door", "faucet")  # modelled better here
OLD_WORLD_KINDS = tuple(k for k in sorted(OLD_KINDS) if k not in OLD_EXCLUDED)


@dataclass
class HouseholdModel(ObjectModel):
    glass: list[Primitive] = field(default_factory=list)  # world frame, labelled; few returns
    support: float = 0.0  # height of the surface the object stands on
    cam_dz: tuple[float, float] = (0.05, 0.45)  # camera height above the look-at point


class _Builder:
    """Collects body, background, glass and parts of one object."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.body: list[Primitive] = []
        self.background: list[Primitive] = []
        self.glass: list[Primitive] = []
        self.parts: list[PartModel] = []

    def part(
        self,
        category: str,
        variant: str,
        mount: str,
        R: np.ndarray,
        origin: np.ndarray,
        prims: list[Primitive],
        params: dict[str, float],
        tag: str = "",
        glass: list[Primitive] | None = None,
    ) -> int:
        i = len(self.parts)
        params = {**params, "household": 1.0}
        T = pose(R, np.asarray(origin, float))
        self.parts.append(PartModel(i, category, variant, mount, T, prims, params, tag))
        for g in glass or []:
            self.glass.append(Primitive(g.kind, T @ g.pose, g.size, i))
        return i

    def model(self, oid: str, kind: str, support: float, cam_dz: tuple[float, float] = (0.05, 0.45)) -> HouseholdModel:
        allp = self.body + [q for p in self.parts for q in p.world_prims()] + self.glass
        pts = np.concatenate([corners(p) for p in allp])
        lo, hi = pts.min(0), pts.max(0)
        return HouseholdModel(
            oid, kind, self.body, self.background, self.parts, (lo + hi) / 2, (hi - lo) / 2, self.glass, support, cam_dz
        )

    def room(self, x_half: float, back_y: float, floor: bool = True, neighbours: tuple[float, float] | None = None):
        """Wall behind, floor, and (sometimes) neighbouring units of height ``neighbours[1]`` beside the object."""
        rng = self.rng
        self.background.append(box([0, back_y + 0.01, 1.2], (2.5, 0.01, 1.2), -2))
        if floor:
            self.background.append(box([0, back_y - 1.0, -0.01], (2.5, 1.0, 0.01), -2))
        if neighbours is not None and rng.random() < 0.6:
            depth, height = neighbours
            for s in (-1, 1):
                if rng.random() < 0.6:
                    w = rng.uniform(0.3, 0.6)
                    cx = s * (x_half + 0.004 + w)
                    self.background.append(box([cx, back_y - depth / 2, height / 2], (w, depth / 2, height / 2), -2))


# ---- part shapes (part frame: z out of the mounting face) -------------------------------------------------------


def _bar(along: np.ndarray, half_len: float, radius: float, standoff: float, z0: float) -> list[Primitive]:
    """A bar handle along ``along`` on two standoffs, rising from the plane z = z0."""
    along = np.asarray(along, float)
    base = np.array([0, 0, z0])
    prims = [cylinder(base + np.array([0, 0, standoff]) - along * half_len, along, radius, 2 * half_len, 0)]
    for s in (-1, 1):
        prims.append(cylinder(base + along * s * half_len * 0.85, [0, 0, 1], radius * 0.8, standoff, 0))
    return prims


def _handle(rng: np.random.Generator, vertical: bool, z0: float, long: bool = False) -> tuple[list[Primitive], dict]:
    """A bar (or, short ones, sometimes a knob) handle at the origin of the face z = z0; grasp point and bar axis."""
    along = np.array([0, 1.0, 0]) if vertical else np.array([1.0, 0, 0])
    if not long and rng.random() < 0.3:
        r, length = rng.uniform(0.012, 0.02), rng.uniform(0.022, 0.035)
        prims = [
            cylinder([0, 0, z0], [0, 0, 1], r * 0.5, length * 0.6, 0),
            cylinder([0, 0, z0 + length * 0.5], [0, 0, 1], r, length * 0.5, 0),
        ]
        return prims, {"gz": z0 + length * 0.75, "knob": 1.0, "bar_half": r, "b": along}
    half_len = rng.uniform(0.12, 0.3) if long else rng.uniform(0.045, 0.12)
    radius, standoff = rng.uniform(0.006, 0.011), rng.uniform(0.025, 0.04)
    return _bar(along, half_len, radius, standoff, z0), {
        "gz": z0 + standoff,
        "knob": 0.0,
        "bar_half": half_len,
        "b": along,
    }


def _vecs(params: dict, **vs: np.ndarray) -> dict:
    for k, v in vs.items():
        params[k + "x"], params[k + "y"], params[k + "z"] = (float(c) for c in v)
    return params


def _panel_part(
    b: _Builder,
    what: str,
    origin: np.ndarray,
    half: tuple[float, float],
    inset: bool,
    hinge: str = "left",
    depth: float = 0.4,
    handle_v: float | None = None,
    long_handle: bool = False,
    state: str | None = None,
    glass_window: bool = False,
) -> int:
    """A drawer or door on a front face at ``origin`` (the panel's centre on the face plane, closed), and its
    handle as a part of its own (framed on the panel's front where it is now; the same motion, in its frame)."""
    rng = b.rng
    pw, ph = half
    pt = rng.uniform(0.016, 0.022) if not long_handle else rng.uniform(0.03, 0.05)
    zc = -pt / 2 if inset else pt / 2
    zf = zc + pt / 2  # the panel's front face (closed)
    prims = [box([0, 0, zc], (pw, ph, pt / 2), 0)]
    glass: list[Primitive] = []
    if what == "drawer":
        vertical = False
        hv = 0.0 if handle_v is None else handle_v
    else:
        vertical = hinge != "bottom"
        hv = (ph - 0.06 if hinge == "bottom" else 0.0) if handle_v is None else handle_v
    hp, hprm = _handle(rng, vertical, zf, long_handle)
    hu = 0.0
    if what == "door" and hinge != "bottom":
        hu = (pw - rng.uniform(0.035, 0.06)) * (1 if hinge == "left" else -1)
    if hprm["knob"] == 0.0 and vertical:
        hprm_half = min(hprm["bar_half"], ph - abs(hv) - 0.03)
        if hprm_half < hprm["bar_half"]:
            hp, hprm = _bar(np.array([0, 1.0, 0]), max(hprm_half, 0.03), 0.008, 0.03, zf), {**hprm, "gz": zf + 0.03}
    if hprm["knob"] == 0.0 and not vertical and hprm["bar_half"] > pw - 0.03:
        hp, hprm = _bar(np.array([1.0, 0, 0]), max(pw - 0.04, 0.03), 0.008, 0.03, zf), {**hprm, "gz": zf + 0.03}
    hprims = [transform_primitive(p, pose(np.eye(3), [hu, hv, 0])) for p in hp]
    g = np.array([hu, hv, hprm["gz"]])
    params: dict[str, float] = {}
    if glass_window and what == "door":
        glass.append(box([0, -ph * 0.1, zf + 0.001], (pw * 0.6, ph * 0.45, 0.002), 0))
    if what == "drawer":
        travel_max = float(np.clip(depth - 0.06, 0.12, 0.5) * rng.uniform(0.75, 0.95))
        state = state or str(rng.choice(["closed", "half", "open"], p=[0.45, 0.25, 0.3]))
        open_ = {"closed": 0.0, "half": rng.uniform(0.3, 0.6) * travel_max, "open": rng.uniform(0.8, 1.0) * travel_max}[
            state
        ]
        # the drawer box behind the front: sides, bottom, back (seen from above when pulled out)
        zb = zc - pt / 2
        d, t, hb = travel_max + 0.04, 0.012, ph * 0.7
        for s in (-1, 1):
            prims.append(box([s * (pw - 0.02), -ph * 0.15, zb - d / 2], (t / 2, hb, d / 2), 0))
        prims.append(box([0, -ph * 0.15 - hb, zb - d / 2], (pw - 0.02, t / 2, d / 2), 0))
        prims.append(box([0, -ph * 0.15, zb - d], (pw - 0.02, hb, t / 2), 0))
        M = pose(np.eye(3), [0, 0, open_])
        prims = [transform_primitive(p, M) for p in prims]
        params = {"open": open_, "travel_max": travel_max, "face_z": zf + open_, "push_dy": min(0.035, ph * 0.6)}
        _vecs(params, g=g + np.array([0, 0, open_]), b=hprm["b"])
        variant = f"{state}_{'knob' if hprm['knob'] else 'bar'}"
        T_rel = M @ pose(np.eye(3), [hu, hv, zf])
        inv = np.linalg.inv(T_rel)
        hparams = {**params, "face_z": 0.0}
        _vecs(hparams, g=inv[:3, :3] @ (g + np.array([0, 0, open_])) + inv[:3, 3])
    else:
        state = state or str(rng.choice(["closed", "ajar", "open"], p=[0.5, 0.2, 0.3]))
        angle = {"closed": 0.0, "ajar": np.radians(rng.uniform(8, 25)), "open": np.radians(rng.uniform(55, 95))}[state]
        hz = zc - pt / 2 if not inset else 0.0
        if hinge == "left":
            h, k = np.array([-pw, 0, hz]), np.array([0, -1.0, 0])
        elif hinge == "right":
            h, k = np.array([pw, 0, hz]), np.array([0, 1.0, 0])
        else:
            h, k = np.array([0, -ph, hz]), np.array([1.0, 0, 0])
        Q = axis_angle(k, angle)
        M = pose(Q, h - Q @ h)
        prims = [transform_primitive(p, M) for p in prims]
        glass = [transform_primitive(p, M) for p in glass]
        if hinge == "bottom":
            c = np.array([0.0, hv - 0.07, zf])
        else:
            c = np.array([(pw - 0.02) * np.sign(hu), hv + (0.1 if hprm["knob"] else 0.0), zf])
        params = {"angle": float(angle)}
        _vecs(params, h=h, k=k, g=g, b=hprm["b"], c=c)
        variant = f"{state}_{hinge}_{'knob' if hprm['knob'] else ('vbar' if vertical else 'hbar')}"
        T_rel = M @ pose(np.eye(3), [hu, hv, zf])
        inv = np.linalg.inv(T_rel)
        # the handle's frame turns with the door: its hinge and closed-pose points mapped into it
        hparams = {**params, "frame_current": 1.0}
        _vecs(hparams, h=inv[:3, :3] @ h + inv[:3, 3], g=inv[:3, :3] @ g + inv[:3, 3], c=inv[:3, :3] @ c + inv[:3, 3])
    T_handle = pose(R_FRONT, origin) @ T_rel
    # The panel is framed where its handle is now, as the handle is (same frame, same motion parameters): its demos
    # start at the frame's origin, as Robobarista's do. DTW-MT weighs each waypoint by exp(-4/m x its distance to
    # the frame's origin, method.md section 1), so a demo that stays far from its origin (a fridge door framed at
    # its closed centre, a drawer pulled out half a metre) costs almost nothing against any other: a hub that
    # DTW-MT calls close to every trajectory and that training learns to retrieve for every pair. The spatial words
    # still order the panels by their closed centres ("s").
    panel_params = _vecs(dict(hparams), s=origin)
    panel_prims = [transform_primitive(p, inv) for p in prims]
    panel_glass = [transform_primitive(p, inv) for p in glass]
    i = b.part(what, variant, "front", T_handle[:3, :3], T_handle[:3, 3], panel_prims, panel_params, glass=panel_glass)
    hprims_local = [transform_primitive(p, inv @ M) for p in hprims]
    b.part("handle", f"{what}_{variant}", "front", T_handle[:3, :3], T_handle[:3, 3], hprims_local, hparams)
    return i


@dataclass
class _Cell:
    what: str  # drawer | door | blank
    u: tuple[float, float]  # face x range (scene x)
    v: tuple[float, float]  # face y range (scene z)
    hinge: str = "left"


def _front(
    b: _Builder,
    x_half: float,
    front_y: float,
    depth: float,
    z0: float,
    z1: float,
    rows: list[tuple[float, list[tuple[str, float, str]]]],
    inset: bool,
    handle_top: bool = False,
    long_handle: bool = False,
) -> list[int]:
    """A carcass from z0 to z1 with a front divided into rows (top first) of cells: drawers, doors, blanks.

    ``rows``: (relative height, [(what, relative width, hinge), ...]). Overlay fronts cover the carcass front with
    3 mm gaps; inset fronts sit flush in a face frame (stiles, rails) in front of a recessed carcass.
    """
    rng = b.rng
    s = rng.uniform(0.02, 0.04) if inset else 0.0  # frame width
    gap = 0.003
    rec = 0.026 if inset else 0.0
    b.body.append(
        box([0, front_y + rec + (depth - rec) / 2, (z0 + z1) / 2], (x_half, (depth - rec) / 2, (z1 - z0) / 2), -1)
    )
    total = sum(r[0] for r in rows)
    avail = (z1 - z0) - 2 * s - s * (len(rows) - 1)
    cells: list[_Cell] = []
    top = z1 - s
    for rh, cols in rows:
        h = avail * rh / total
        wsum = sum(c[1] for c in cols)
        wav = 2 * x_half - 2 * s - s * (len(cols) - 1)
        left = -x_half + s
        for what, cw, hinge in cols:
            w = wav * cw / wsum
            cells.append(_Cell(what, (left, left + w), (top - h, top), hinge))
            left += w + s
        top -= h + s
    if inset:  # face frame: the front rectangle minus the cells, as strips
        yc, yh = front_y + rec / 2, rec / 2
        b.body += [
            box([-x_half + s / 2, yc, (z0 + z1) / 2], (s / 2, yh, (z1 - z0) / 2), -1),
            box([x_half - s / 2, yc, (z0 + z1) / 2], (s / 2, yh, (z1 - z0) / 2), -1),
        ]
        edges = sorted({c.v[0] for c in cells} | {c.v[1] for c in cells} | {z0, z1})
        for lo, hi in itertools.pairwise(edges):
            covered = [c for c in cells if c.v[0] <= lo + 1e-9 and c.v[1] >= hi - 1e-9]
            if not covered:  # a rail across
                b.body.append(box([0, yc, (lo + hi) / 2], (x_half - s, yh, (hi - lo) / 2), -1))
            else:  # mullions between the cells of this row
                us = sorted(covered, key=lambda c: c.u[0])
                for a, c in itertools.pairwise(us):
                    b.body.append(
                        box([(a.u[1] + c.u[0]) / 2, yc, (lo + hi) / 2], ((c.u[0] - a.u[1]) / 2, yh, (hi - lo) / 2), -1)
                    )
    out = []
    for c in cells:
        cu, cv = (c.u[0] + c.u[1]) / 2, (c.v[0] + c.v[1]) / 2
        half = ((c.u[1] - c.u[0]) / 2 - gap, (c.v[1] - c.v[0]) / 2 - gap)
        origin = np.array([cu, front_y, cv])
        if c.what == "blank":
            zc = -0.009 if inset else 0.009
            b.body.append(box(origin + np.array([0, -zc, 0]), (half[0], 0.009, half[1]), -1))
            continue
        hv = None
        if c.what == "door" and c.hinge != "bottom":
            hv = (half[1] - 0.09) * (1 if handle_top else -1) if half[1] > 0.2 else 0.0
        out.append(_panel_part(b, c.what, origin, half, inset, c.hinge, depth, hv, long_handle))
    return out


def _doors_row(rng: np.random.Generator, n: int) -> list[tuple[str, float, str]]:
    if n == 1:
        return [("door", 1.0, "left" if rng.random() < 0.5 else "right")]
    return [("door", 1.0, "left"), ("door", 1.0, "right")]


# ---- object kinds -----------------------------------------------------------------------------------------------


def _base_cabinet(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    w, d = rng.uniform(0.3, 0.9), rng.uniform(0.5, 0.6)
    h = rng.uniform(0.82, 0.88)
    xh = w / 2
    front_y = -d / 2
    plinth = rng.uniform(0.08, 0.12)
    ndoor = 1 if w < 0.5 else 2
    layout = rng.random()
    if layout < 0.45:
        rows = [(0.2, [("drawer", 1.0, "")] * (1 if w < 0.6 else 2)), (0.8, _doors_row(rng, ndoor))]
    elif layout < 0.75:
        rows = [(1.0, [("drawer", 1.0, "")])] * int(rng.integers(3, 5))
    else:
        rows = [(1.0, _doors_row(rng, ndoor))]
    b.background.append(box([0, front_y + d / 2 - 0.02, plinth / 2], (xh, d / 2 - 0.04, plinth / 2), -2))  # plinth
    b.background.append(box([0, front_y + d / 2 - 0.02, h + 0.02], (xh + 0.6, d / 2 + 0.03, 0.02), -2))  # worktop
    _front(b, xh, front_y, d, plinth, h, rows, inset=rng.random() < 0.4)
    b.room(xh, front_y + d, neighbours=(d, h))
    return b.model(oid, kind, 0.0)


def _wall_cabinet(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    w, d, h = rng.uniform(0.3, 0.9), rng.uniform(0.28, 0.36), rng.uniform(0.45, 0.75)
    z0 = rng.uniform(1.35, 1.5)
    b.background.append(box([0, -0.3, 0.9], (1.2, 0.3, 0.02), -2))  # the worktop below
    _front(
        b, w / 2, -d, d, z0, z0 + h, [(1.0, _doors_row(rng, 1 if w < 0.5 else 2))], rng.random() < 0.3, handle_top=False
    )
    b.room(w / 2, 0.0, floor=False)
    m = b.model(oid, kind, 0.9, cam_dz=(-0.35, 0.05))
    return m


def _chest_of_drawers(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    table_top = kind == "drawer unit"
    if table_top:
        w, d, h = rng.uniform(0.22, 0.42), rng.uniform(0.22, 0.35), rng.uniform(0.18, 0.4)
        support, nrows = rng.uniform(0.7, 0.9), int(rng.integers(2, 5))
    else:
        w, d, h = rng.uniform(0.5, 1.0), rng.uniform(0.38, 0.5), rng.uniform(0.7, 1.1)
        support, nrows = 0.0, int(rng.integers(3, 6))
    rows: list[tuple[float, list[tuple[str, float, str]]]] = []
    for r in range(nrows):
        two = (not table_top) and r == 0 and rng.random() < 0.4
        rows.append((0.8 if r == 0 else 1.0, [("drawer", 1.0, "")] * (2 if two else 1)))
    z0 = support + (0.0 if table_top else rng.uniform(0.05, 0.12))
    if not table_top:
        b.background.append(box([0, 0, z0 / 2], (w / 2 - 0.02, d / 2 - 0.02, z0 / 2), -2))  # legs / plinth
    else:
        b.background.append(box([0, 0.1, support - 0.015], (0.8, 0.5, 0.015), -2))  # table
    b.body.append(box([0, 0, z0 + h + 0.01], (w / 2 + 0.01, d / 2 + 0.01, 0.01), -1))  # top board
    _front(b, w / 2, -d / 2, d, z0, z0 + h, rows, inset=rng.random() < 0.35)
    b.room(w / 2, d / 2 + rng.uniform(0.0, 0.3), floor=not table_top)
    return b.model(oid, kind, support)


def _fridge(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    w, d, h = rng.uniform(0.55, 0.75), rng.uniform(0.6, 0.7), rng.uniform(1.45, 1.85)
    hinge = "left" if rng.random() < 0.5 else "right"
    layout = rng.random()
    if layout < 0.35:
        rows = [(1.0, [("door", 1.0, hinge)])]
    elif layout < 0.7:
        rows = [(0.3, [("door", 1.0, hinge)]), (0.7, [("door", 1.0, hinge)])]
    else:
        rows = [(0.65, [("door", 1.0, hinge)]), (0.35, [("drawer", 1.0, "")])]
    _front(b, w / 2, -d / 2, d, 0.05, h, rows, inset=False, long_handle=True)
    b.room(w / 2, d / 2 + 0.03, neighbours=(0.6, 0.9))
    return b.model(oid, kind, 0.0, cam_dz=(0.0, 0.35))


def _knob_row(b: _Builder, n: int, face_R: np.ndarray, center: np.ndarray, span: float, mount: str) -> None:
    rng = b.rng
    bar = rng.random() < 0.6
    for i in range(n):
        u = (i - (n - 1) / 2) * span / max(n - 1, 1)
        v = "bar_h" if bar else "round"
        if bar and rng.random() < 0.4:
            v = "bar_cw" if rng.random() < 0.5 else "bar_ccw"
        prims, params = _knob(rng, v)
        b.part("knob", v, mount, face_R, center + face_R[:, 0] * u, prims, params)


def _range_cooker(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    w, d, h = rng.uniform(0.5, 0.65), rng.uniform(0.55, 0.62), rng.uniform(0.86, 0.92)
    front_y = -d / 2
    panel_h = rng.uniform(0.08, 0.11)
    drawer = rng.random() < 0.5
    oven_top = h - panel_h
    rows: list[tuple[float, list[tuple[str, float, str]]]] = [(0.78, [("door", 1.0, "bottom")])]
    if drawer:
        rows.append((0.22, [("drawer", 1.0, "")]))
    ids = _front(b, w / 2, front_y, d, 0.06, oven_top, rows, inset=False)
    # glass window of the oven door is modelled by _panel_part for doors made with glass_window; add it here
    door = b.parts[ids[0]]
    if door.params["angle"] == 0.0:
        pw = 0.8 * (w / 2)
        glass_pose = closed_frame(door) @ pose(np.eye(3), [0, 0, 0.022])
        b.glass.append(Primitive(0, glass_pose, (pw * 0.75, 0.12, 0.002), door.index))
    b.body.append(box([0, 0, oven_top + panel_h / 2], (w / 2, d / 2, panel_h / 2), -1))  # control panel
    b.body.append(box([0, 0, h + 0.005], (w / 2, d / 2, 0.005), -1))  # hob plate
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.body.append(cylinder([sx * w / 4, sy * d / 5, h + 0.01], [0, 0, 1], rng.uniform(0.04, 0.06), 0.012, -1))
    n = int(rng.integers(3, 6))
    _knob_row(b, n, R_FRONT, np.array([0, front_y, oven_top + panel_h / 2]), w * rng.uniform(0.55, 0.8), "front")
    b.room(w / 2, d / 2 + 0.02, neighbours=(d, h))
    return b.model(oid, kind, 0.0)


def _hob(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    top = rng.uniform(0.86, 0.92)
    w, d = rng.uniform(0.5, 0.8), rng.uniform(0.45, 0.55)
    b.background.append(box([0, 0, top / 2], (w / 2 + 0.5, d / 2 + 0.05, top / 2), -2))  # counter
    b.body.append(box([0, 0, top + 0.004], (w / 2, d / 2, 0.004), -1))  # glass-ceramic top
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.body.append(
                cylinder([sx * w / 4, sy * d / 6 + 0.03, top + 0.008], [0, 0, 1], rng.uniform(0.05, 0.09), 0.008, -1)
            )
    n = int(rng.integers(3, 6))
    if rng.random() < 0.5:  # knobs on the top, along the front edge
        _knob_row(b, n, R_TOP, np.array([0, -d / 2 + 0.05, top + 0.008]), w * rng.uniform(0.5, 0.8), "top")
    else:  # on a front fascia below the counter edge
        b.body.append(box([0, -d / 2 - 0.06, top - 0.04], (w / 2, 0.006, 0.035), -1))
        _knob_row(b, n, R_FRONT, np.array([0, -d / 2 - 0.066, top - 0.04]), w * rng.uniform(0.5, 0.8), "front")
    b.room(w / 2, d / 2 + 0.1)
    return b.model(oid, kind, top, cam_dz=(0.3, 0.6))


def _button_at(b: _Builder, mount: str, R: np.ndarray, origin: np.ndarray, small: bool = True) -> None:
    rng = b.rng
    length = rng.uniform(0.002, 0.006) if small else rng.uniform(0.004, 0.009)
    r = rng.uniform(0.008, 0.014)
    if rng.random() < 0.5:
        prims = [cylinder([0, 0, 0], [0, 0, 1], r, length, 0)]
    else:
        prims = [box([0, 0, length / 2], (r * 1.2, r * rng.uniform(0.6, 0.9), length / 2), 0)]
    b.part("button", "push", mount, R, origin, prims, {"r": r, "length": length})


def _microwave(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    support = rng.uniform(0.86, 0.92)
    w, d, h = rng.uniform(0.44, 0.56), rng.uniform(0.33, 0.42), rng.uniform(0.26, 0.33)
    front_y = -d / 2
    b.background.append(box([0, 0.1, support / 2], (1.0, 0.4, support / 2), -2))  # counter
    b.body.append(box([0, 0, support + h / 2], (w / 2, d / 2, h / 2), -1))
    ctrl = rng.uniform(0.1, 0.14)
    dw = w - ctrl
    door_c = np.array([-w / 2 + dw / 2, front_y, support + h / 2])
    _panel_part(b, "door", door_c, (dw / 2 - 0.01, h / 2 - 0.015), False, "left", d, 0.0, False, glass_window=True)
    cx = w / 2 - ctrl / 2
    b.body.append(box([cx, front_y - 0.002, support + h / 2], (ctrl / 2 - 0.005, 0.002, h / 2 - 0.01), -1))
    nb = int(rng.integers(1, 4))
    for i in range(nb):
        _button_at(b, "front", R_FRONT, np.array([cx, front_y - 0.004, support + h * (0.3 + 0.13 * i)]))
    if rng.random() < 0.7:
        prims, params = _dial(rng) if rng.random() < 0.5 else _knob(rng, "round")
        cat = "dial" if "ridge_angle" in params else "knob"
        b.part(
            cat,
            cat if cat == "dial" else "round",
            "front",
            R_FRONT,
            np.array([cx, front_y - 0.004, support + h * 0.78]),
            prims,
            params,
        )
    b.room(w / 2, d / 2 + rng.uniform(0.02, 0.2), floor=False)
    return b.model(oid, kind, support)


def _safe(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    s = rng.uniform(0.3, 0.5)
    w, d, h = s * rng.uniform(0.9, 1.2), s, s * rng.uniform(0.8, 1.1)
    hinge = "left" if rng.random() < 0.6 else "right"
    ids = _front(b, w / 2, -d / 2, d, 0.0, h, [(1.0, [("door", 1.0, hinge)])], inset=True)
    door = b.parts[ids[0]]
    if door.params["angle"] == 0.0:  # a dial and a keypad on the closed door
        T = closed_frame(door)
        sgn = 1 if hinge == "left" else -1
        if rng.random() < 0.6:
            prims, params = _dial(rng)
            b.part("dial", "dial", "front", T[:3, :3], T[:3, 3] + T[:3, :3] @ [-0.05 * sgn, 0.06, 0.0], prims, params)
        for i in range(int(rng.integers(0, 3))):
            _button_at(b, "front", T[:3, :3], T[:3, 3] + T[:3, :3] @ [-0.05 * sgn + 0.025 * i, -0.05, 0.0])
    b.room(w / 2, d / 2 + rng.uniform(0.0, 0.2))
    return b.model(oid, kind, 0.0)


def _dishwasher(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    w, d, h = rng.uniform(0.44, 0.6), rng.uniform(0.55, 0.6), rng.uniform(0.8, 0.86)
    ids = _front(b, w / 2, -d / 2, d, 0.1, h, [(1.0, [("door", 1.0, "bottom")])], inset=False)
    b.background.append(box([0, 0, h + 0.03], (w / 2 + 0.6, d / 2 + 0.03, 0.02), -2))  # worktop
    door = b.parts[ids[0]]
    if door.params["angle"] == 0.0:
        T = closed_frame(door)
        ph = (h - 0.1) / 2
        for i in range(int(rng.integers(1, 4))):
            _button_at(b, "front", T[:3, :3], T[:3, 3] + T[:3, :3] @ [w * 0.2 + 0.03 * i, ph - 0.025, 0.02])
    b.room(w / 2, d / 2 + 0.02, neighbours=(d, h))
    return b.model(oid, kind, 0.0)


def _spout_part(b: _Builder, column_r: float, origin: np.ndarray) -> None:
    rng = b.rng
    L, r = rng.uniform(0.12, 0.24), rng.uniform(0.01, 0.016)
    drop = rng.uniform(0.03, 0.06)
    prims = [
        cylinder([0, 0, 0], [0, 0, 1], r, L, 0),
        cylinder([0, 0, L - r], [0, -1.0, 0], r * 0.9, drop, 0),
    ]
    params = {"swing_r": column_r, "length": L}
    _vecs(params, g=np.array([0, r, L * 0.7]))
    b.part("spout", "swivel", "front", R_FRONT, origin, prims, params)


def _counter_sink(b: _Builder, top: float, w: float) -> None:
    b.background.append(box([0, -0.1, top / 2], (w / 2 + 0.4, 0.4, top / 2), -2))
    b.background.append(box([0, -0.28, top + 0.004], (0.25, 0.18, 0.004), -2))  # sink rim


def _mixer_tap(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    top = rng.uniform(0.86, 0.92)
    _counter_sink(b, top, 0.6)
    cr, ch = rng.uniform(0.02, 0.03), rng.uniform(0.14, 0.3)
    b.body.append(cylinder([0, 0, top], [0, 0, 1], cr, ch, -1))
    b.body.append(cylinder([0, 0, top], [0, 0, 1], cr * 1.5, 0.012, -1))
    raised = rng.random() < 0.5
    ang = np.radians(rng.uniform(15, 30) if raised else rng.uniform(-3, 5))
    L, thick, wid = rng.uniform(0.07, 0.12), rng.uniform(0.008, 0.012), rng.uniform(0.012, 0.02)
    A = np.array([0, -np.cos(ang), np.sin(ang)])
    pv = np.array([0, 0, 0.015])
    from dme.data.synthetic.geometry import frame_with_z

    Ra = frame_with_z(A, np.array([1.0, 0, 0]))
    prims = [
        cylinder([0, 0, 0], [0, 0, 1], cr * 0.95, 0.03, 0),
        box(pv + A * L / 2, (wid / 2, thick / 2, L / 2), 0, Ra),
    ]
    params = {"thick": thick}
    _vecs(params, l=pv + A * L * 0.9, p=pv)
    b.part("mixer", "raised" if raised else "lowered", "top", R_TOP, np.array([0, 0, top + ch]), prims, params)
    _spout_part(b, cr, np.array([0, -cr, top + ch - rng.uniform(0.03, 0.06)]))
    b.room(0.4, 0.2)
    return b.model(oid, kind, top, cam_dz=(0.3, 0.6))


def _basin_taps(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    top = rng.uniform(0.8, 0.92)
    _counter_sink(b, top, 0.5)
    gap = rng.uniform(0.08, 0.13)
    cross = rng.random() < 0.5
    for s, tag in ((-1, "hot"), (1, "cold")):
        ph = rng.uniform(0.04, 0.08)
        b.body.append(cylinder([s * gap, 0, top], [0, 0, 1], 0.02, ph, -1))
        prims, params = _knob(rng, "bar_h")
        if cross:
            prims.append(box([0, 0, params["length"] - 0.008], (0.006, params["r"] * 1.05, 0.008), 0))
        b.part("tap", "cross" if cross else "bar_h", "top", R_TOP, np.array([s * gap, 0, top + ph]), prims, params, tag)
    cr, ch = 0.02, rng.uniform(0.06, 0.16)
    b.body.append(cylinder([0, 0, top], [0, 0, 1], cr, ch, -1))
    _spout_part(b, cr, np.array([0, -cr, top + ch - 0.03]))
    b.room(0.4, 0.2)
    return b.model(oid, kind, top, cam_dz=(0.3, 0.6))


def _sash_prims(
    rng: np.random.Generator, pw: float, ph: float, zc: float, t: float
) -> tuple[list[Primitive], list[Primitive]]:
    f = rng.uniform(0.03, 0.05)
    prims = [
        box([-pw + f / 2, 0, zc], (f / 2, ph, t / 2), 0),
        box([pw - f / 2, 0, zc], (f / 2, ph, t / 2), 0),
        box([0, ph - f / 2, zc], (pw - f, f / 2, t / 2), 0),
        box([0, -ph + f / 2, zc], (pw - f, f / 2, t / 2), 0),
    ]
    return prims, [box([0, 0, zc], (pw - f, ph - f, 0.003), 0)]


def _sliding(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    """A sliding window (two sashes side by side, or one lifting sash) or a wardrobe with two sliding doors."""
    rng = b.rng
    window = kind == "sliding window"
    if window:
        w, h = rng.uniform(0.6, 1.2), rng.uniform(0.5, 1.0)
        z0, depth = rng.uniform(0.85, 1.1), rng.uniform(0.06, 0.1)
        lift = rng.random() < 0.3
    else:
        w, h = rng.uniform(1.0, 1.6), rng.uniform(1.8, 2.1)
        z0, depth, lift = 0.05, rng.uniform(0.55, 0.62), False
        b.body.append(box([0, depth / 2, z0 + h / 2], (w / 2, depth / 2 - 0.06, h / 2), -1))  # carcass behind
    f = rng.uniform(0.04, 0.07)
    fy = 0.0  # the frame's front plane
    for c, hh in (
        ([0, fy + 0.03, z0 + h + f / 2], (w / 2 + f, 0.03, f / 2)),
        ([0, fy + 0.03, z0 - f / 2], (w / 2 + f, 0.03, f / 2)),
    ):
        b.body.append(box(c, hh, -1))
    for s in (-1, 1):
        b.body.append(box([s * (w / 2 + f / 2), fy + 0.03, z0 + h / 2], (f / 2, 0.03, h / 2 + f), -1))
    n_sash = 2
    parts_made = 0
    for i in range(n_sash):
        if lift:
            pw, ph = w / 2, h / 4
            v = -h / 4 if i == 0 else h / 4
            u, track = 0.0, 0.02 if i == 0 else 0.045
        else:
            pw, ph = w / 4 + 0.01, h / 2
            u, v = (-w / 4 if i == 0 else w / 4), 0.0
            track = 0.02 if i == 0 else 0.045
        t = 0.02
        origin = np.array([u, fy + track, z0 + h / 2 + v])
        movable = (lift and i == 0) or (not lift)
        prims, glass = (
            _sash_prims(rng, pw, ph, -t / 2, t) if window else ([box([0, 0, -t / 2], (pw, ph, t / 2), 0)], [])
        )
        if not movable or (parts_made and rng.random() < 0.3):
            for p in prims + glass:
                b.body.append(Primitive(p.kind, pose(R_FRONT, origin) @ p.pose, p.size, -1))
            continue
        inner = 1 if i == 0 else -1  # the left sash opens to the right, the right one to the left
        if lift:
            gu, gv, direction = 0.0, -ph + 0.03, np.array([0, 1.0, 0])
            hp = _bar(np.array([1.0, 0, 0]), rng.uniform(0.04, 0.08), 0.006, 0.025, 0.0)
            bar_axis = np.array([1.0, 0, 0])
        else:
            gu, gv, direction = (
                inner * (pw - 0.03),
                rng.uniform(-0.1, 0.1) if window else 0.0,
                np.array([inner * 1.0, 0, 0]),
            )
            hp = _bar(
                np.array([0, 1.0, 0]), rng.uniform(0.05, 0.1) if window else rng.uniform(0.1, 0.2), 0.006, 0.025, 0.0
            )
            bar_axis = np.array([0, 1.0, 0])
        prims += [transform_primitive(p, pose(np.eye(3), [gu, gv, 0])) for p in hp]
        travel_max = (2 * ph - 0.1) if lift else (2 * pw - 0.1)
        state = rng.choice(["closed", "part"], p=[0.6, 0.4])
        offset = 0.0 if state == "closed" else rng.uniform(0.2, 0.6) * travel_max
        shift = pose(np.eye(3), direction * offset)
        prims = [transform_primitive(p, shift) for p in prims]
        glass = [transform_primitive(p, shift) for p in glass]
        params = {
            "travel": float(rng.uniform(0.25, 0.5) * travel_max),
            "offset": float(offset),
            "dir_sign": float(inner),
        }
        # framed at its handle where it is now (as drawers and doors are: demos start at the frame's origin); the
        # closed centre ("s") orders the spatial words
        at = np.array([gu, gv, 0.0]) + direction * offset
        back = pose(np.eye(3), -at)
        prims = [transform_primitive(p, back) for p in prims]
        glass = [transform_primitive(p, back) for p in glass]
        _vecs(params, g=np.array([0.0, 0.0, 0.025]), b=bar_axis, d=direction, s=origin)
        cat = "window" if window else "sliding door"
        variant = f"{'lift' if lift else 'side'}_{state}"
        b.part(cat, variant, "front", R_FRONT, origin + R_FRONT @ at, prims, params, glass=glass)
        parts_made += 1
    b.room(w / 2 + f, 0.06 if window else depth)
    if window:
        b.background.append(box([0, -0.1, z0 - f - 0.01], (w / 2 + f + 0.05, 0.12, 0.01), -2))  # sill
    support = z0 - f if window else 0.0
    return b.model(oid, kind, support, cam_dz=(-0.1, 0.3) if window else (0.0, 0.4))


def _switch_plate(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    n = int(rng.integers(1, 4))
    z = rng.uniform(1.0, 1.3)
    pw = 0.04 + 0.03 * n
    b.body.append(box([0, -0.004, z], (pw, 0.004, 0.045), -1))
    toggle = rng.random() < 0.4
    for i in range(n):
        up = bool(rng.random() < 0.5)
        prims, params = _switch(rng, "toggle" if toggle else "rocker", up)
        params["state_up"] = float(up)
        x = (i - (n - 1) / 2) * 0.055
        b.part(
            "switch",
            f"{'toggle' if toggle else 'rocker'}_{'up' if up else 'down'}",
            "front",
            R_FRONT,
            [x, -0.008, z],
            prims,
            params,
        )
    b.room(pw, 0.0, floor=False)
    return b.model(oid, kind, z - 0.3, cam_dz=(-0.1, 0.25))


def _kettle_or_pot(b: _Builder, oid: str, kind: str) -> HouseholdModel:
    rng = b.rng
    support = rng.uniform(0.72, 0.92)
    b.background.append(box([0, 0.1, support - 0.015], (0.8, 0.45, 0.015), -2))
    pot = kind == "cooking pot"
    r = rng.uniform(0.09, 0.14) if pot else rng.uniform(0.07, 0.095)
    h = rng.uniform(0.1, 0.16) if pot else rng.uniform(0.17, 0.24)
    b.body.append(cylinder([0, 0, support], [0, 0, 1], r, h, -1))
    if not pot:
        b.body.append(cylinder([0, 0, support], [0, 0, 1], r * 1.1, 0.02, -1))  # base
        b.body.append(cylinder([-r * 0.8, 0, support + h * 0.6], [-1.0, 0, 0.6], 0.015, 0.08, -1))  # spout
    # lid knob
    lk = rng.uniform(0.012, 0.02)
    prims = [cylinder([0, 0, 0], [0, 0, 1], lk * 0.6, 0.012, 0), cylinder([0, 0, 0.012], [0, 0, 1], lk, 0.014, 0)]
    params = {"lift": rng.uniform(0.05, 0.1), "r": lk}
    _vecs(params, g=np.array([0, 0, 0.02]), b=np.array([1.0, 0, 0]))
    b.part("lid knob", "lid", "top", R_TOP, [0, 0, support + h], prims, params)
    sides = (
        (("left", R_LEFT, -1), ("right", R_RIGHT, 1))
        if pot
        else ((("right", R_RIGHT, 1),) if rng.random() < 0.5 else (("left", R_LEFT, -1),))
    )
    for mount, R, s in sides:
        if pot:  # a loop handle, horizontal along the side
            hp = _bar(np.array([1.0, 0, 0]), rng.uniform(0.03, 0.05), 0.007, rng.uniform(0.025, 0.04), 0.0)
            axis, v = np.array([1.0, 0, 0]), h * 0.8
        else:  # a kettle's upright handle
            hp = _bar(np.array([0, 1.0, 0]), rng.uniform(0.05, 0.08), 0.011, rng.uniform(0.035, 0.05), 0.0)
            axis, v = np.array([0, 1.0, 0]), h * 0.55
        standoff = hp[1].size[1] * 2
        params = {"lift": rng.uniform(0.1, 0.2)}
        _vecs(params, g=np.array([0, 0, standoff]), b=axis)
        b.part("carry handle", "loop" if pot else "upright", mount, R, [s * r, 0, support + v], hp, params)
    if not pot and rng.random() < 0.6:  # the lid-release button on top, on the handle's side
        _button_at(b, "top", R_TOP, np.array([sides[0][2] * r * 0.6, 0, support + h]))
    if not pot and rng.random() < 0.6:
        prims, params = _switch(rng, "rocker", bool(rng.random() < 0.5))
        params["state_up"] = float(params["tilt"] > 0)
        b.part(
            "switch",
            f"rocker_{'up' if params['tilt'] > 0 else 'down'}",
            "front",
            R_FRONT,
            [0, -r * 1.1, support + 0.01],
            prims,
            params,
        )
    b.room(0.5, rng.uniform(0.2, 0.5), floor=False)
    return b.model(oid, kind, support, cam_dz=(0.2, 0.5))


HOUSEHOLD_KINDS = {
    "kitchen cabinet": (_base_cabinet, 2.0),
    "wall cabinet": (_wall_cabinet, 1.0),
    "chest of drawers": (_chest_of_drawers, 1.5),
    "drawer unit": (_chest_of_drawers, 1.0),
    "fridge": (_fridge, 1.5),
    "range cooker": (_range_cooker, 1.5),
    "hob": (_hob, 1.0),
    "microwave oven": (_microwave, 1.2),
    "safe": (_safe, 0.8),
    "dishwasher": (_dishwasher, 0.8),
    "kitchen tap": (_mixer_tap, 2.0),
    "basin taps": (_basin_taps, 1.3),
    "sliding window": (_sliding, 1.3),
    "wardrobe": (_sliding, 0.7),
    "wall switches": (_switch_plate, 0.8),
    "kettle": (_kettle_or_pot, 0.8),
    "cooking pot": (_kettle_or_pot, 0.8),
}


def random_kind(rng: np.random.Generator, old_share: float) -> str:
    """A household kind, or with probability ``old_share`` one of the old appliance kinds (``OLD_WORLD_KINDS``)."""
    if rng.random() < old_share:
        return OLD_WORLD_KINDS[int(rng.integers(len(OLD_WORLD_KINDS)))]
    names = sorted(HOUSEHOLD_KINDS)
    w = np.array([HOUSEHOLD_KINDS[n][1] for n in names])
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def make_household_object(rng: np.random.Generator, object_id: str, kind: str) -> ObjectModel:
    if kind in HOUSEHOLD_KINDS:
        return HOUSEHOLD_KINDS[kind][0](_Builder(rng), object_id, kind)
    if kind in OLD_KINDS:
        return make_object(rng, object_id, kind)
    raise ValueError(
        f"unknown household kind {kind!r}; choose one of {sorted(HOUSEHOLD_KINDS) + list(OLD_WORLD_KINDS)}"
    )


# ---- motions ----------------------------------------------------------------------------------------------------


def household_motion(part: PartModel, rng: np.random.Generator) -> str | None:
    """The motion label of a household part, or None for the categories the old world's ``motion_of`` handles."""
    c, v = part.category, part.variant
    if c == "drawer":
        state = v.split("_")[0]
        if state == "half":
            return "drawer_pull_open" if rng.random() < 0.5 else "drawer_push_closed"
        return "drawer_pull_open" if state == "closed" else "drawer_push_closed"
    if c == "door":
        state = v.split("_")[0]
        if state == "ajar":
            return "door_pull_open" if rng.random() < 0.5 else "door_push_closed"
        return "door_pull_open" if state == "closed" else "door_push_closed"
    if c == "handle" and part.params.get("household"):  # a drawer's or door's own handle: its panel's motion
        what, state = v.split("_")[:2]
        if what == "drawer":
            pull = state == "closed" or (state == "half" and rng.random() < 0.5)
            return "drawer_pull_open" if pull else "drawer_push_closed"
        pull = state == "closed" or (state == "ajar" and rng.random() < 0.5)
        return "door_pull_open" if pull else "door_push_closed"
    if c == "knob" and part.params.get("household"):
        if v in ("bar_cw", "bar_ccw"):
            return f"knob_rotate_{v[4:]}"
        return "knob_rotate_cw" if rng.random() < 0.5 else "knob_rotate_ccw"
    if c == "tap":
        return "knob_rotate_cw" if rng.random() < 0.5 else "knob_rotate_ccw"
    if c == "button" and part.params.get("household"):
        return "button_push"
    if c == "mixer":
        first = "mixer_push_down" if v == "raised" else "mixer_lift"
        return (first, "mixer_turn_left", "mixer_turn_right")[int(rng.choice(3, p=[0.5, 0.25, 0.25]))]
    if c == "spout":
        return "spout_swing_left" if rng.random() < 0.5 else "spout_swing_right"
    if c in ("window", "sliding door"):
        if v.startswith("lift"):
            return "sash_slide_up"
        opening = "sash_slide_right" if part.params["dir_sign"] > 0 else "sash_slide_left"
        closing = "sash_slide_left" if part.params["dir_sign"] > 0 else "sash_slide_right"
        return opening if v.endswith("closed") or rng.random() < 0.5 else closing
    if c in ("carry handle", "lid knob"):
        return "handle_lift_object"
    return None


def position_group(part: PartModel) -> str:
    """Parts named relative to each other ("the left one"): one category, drawer and door handles apart."""
    return f"handle:{part.variant.split('_')[0]}" if part.category == "handle" else part.category


def position_of(part: PartModel) -> np.ndarray:
    """Where a part sits for the spatial words and the camera's aim (object frame): a drawer's or door's closed
    centre on its face (``s``; its frame is at its handle), else its frame's origin."""
    if "sx" in part.params:
        return np.array([part.params["sx"], part.params["sy"], part.params["sz"]])
    return part.frame[:3, 3]


def closed_frame(panel: PartModel) -> np.ndarray:
    """A closed drawer's or door's frame at its centre on the face (its part frame is at its handle)."""
    return pose(panel.frame[:3, :3], position_of(panel))


# ---- the view ---------------------------------------------------------------------------------------------------


def household_pose(rng: np.random.Generator, model: ObjectModel, cfg: SensorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Sensor origin and camera rotation: 0.6–1.2 m in front of the object, 0.15–0.25 m to the side (more towards
    side-mounted parts), above the support, looking at the parts' centre with a few cm of jitter."""
    centres = np.array([position_of(p) for p in model.parts])
    target = centres.mean(0) + rng.normal(0, 0.03, 3)
    front_y = min(float(c[1]) for c in centres)
    mounts = {p.mount for p in model.parts}
    side = rng.uniform(0.15, 0.25) * (1 if rng.random() < 0.5 else -1)
    if "right" in mounts and "left" not in mounts:
        side = rng.uniform(0.3, 0.5)
    elif "left" in mounts and "right" not in mounts:
        side = -rng.uniform(0.3, 0.5)
    support = getattr(model, "support", 0.0)
    cam_dz = getattr(model, "cam_dz", (0.05, 0.45))
    z = max(support + rng.uniform(0.35, 0.75), target[2] + rng.uniform(*cam_dz))
    if cam_dz[0] < 0:  # wall-mounted units above: the camera may look up at them
        z = target[2] + rng.uniform(*cam_dz)
    origin = np.array([target[0] + side, front_y - rng.uniform(*cfg.distance), z])
    fwd = target - origin
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return origin, np.stack([right, np.cross(fwd, right), fwd], axis=1)


def household_view(
    rng: np.random.Generator, model: ObjectModel, n_points: int, cfg: SensorConfig, min_points: int
) -> tuple[View, np.ndarray]:
    """The best of up to 6 views (most parts seen with ``min_points``); returns the view and per-part counts."""
    prims = model.primitives()
    focus = model.body + [q for p in model.parts for q in p.world_prims()]
    glass = list(getattr(model, "glass", []))
    best: tuple[int, View, np.ndarray] | None = None
    for _attempt in range(6):
        origin, R = household_pose(rng, model, cfg)
        view = render(rng, prims, focus, origin, R, n_points, cfg, protect=len(model.parts), glass=glass or None)
        counts = np.bincount(view.labels[view.labels >= 0], minlength=len(model.parts))
        score = int(np.sum(counts >= min_points))
        if best is None or score > best[0]:
            best = (score, view, counts)
        if score == len(model.parts):
            break
    assert best is not None
    return best[1], best[2]


HOUSEHOLD_SENSOR = REALSENSE

__all__ = [
    "HOUSEHOLD_KINDS",
    "HOUSEHOLD_SENSOR",
    "OLD_WORLD_KINDS",
    "HouseholdModel",
    "household_motion",
    "household_view",
    "make_household_object",
    "position_group",
    "random_kind",
]
