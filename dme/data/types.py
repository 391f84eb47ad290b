"""The data model of the DME paper: waypoints, trajectories, parts, instructions, manuals, scenes, demos.

Everything is validated on construction; an invalid value raises :class:`DataError` naming the field,
e.g. ``DataError("waypoint[3].orientation: quaternion norm 0.8 is not 1 (xyzw unit quaternion expected)")``.

Conventions (docs/method.md §2):
* positions in metres, orientations unit quaternions in **xyzw** order;
* trajectories and part point clouds live in the **part frame**; ``Part.frame`` is the 4×4 transform
  ``T_scene_part`` that maps part-frame coordinates into the scene (sensor) frame;
* gripper states are ``open``, ``closed`` and ``holding`` (aliases ``close`` and ``hold`` accepted), coded
  0, 1, 2 — the order of the one-hot encoding of the 150-d trajectory vector.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

QUATERNION_TOLERANCE = 1e-3  # |‖q‖ − 1| allowed before a quaternion is called non-unit
_UNIT_EXACT = 4 * np.finfo(np.float64).eps  # |‖q‖ − 1| below which a quaternion is kept as it is


class DataError(ValueError):
    """An invalid value in the data model; the message names the offending field."""


class Gripper(IntEnum):
    """Gripper state of a waypoint; the integer is its one-hot position in the 150-d encoding."""

    OPEN = 0
    CLOSED = 1
    HOLDING = 2

    @classmethod
    def parse(cls, value: Any, field_name: str = "gripper") -> Gripper:
        """Accept ``open``/``closed``/``holding`` (and ``close``/``hold``), an existing state, or 0/1/2."""
        if isinstance(value, Gripper):
            return value
        if isinstance(value, int | np.integer) and not isinstance(value, bool) and 0 <= int(value) <= 2:
            return cls(int(value))
        if isinstance(value, str):
            key = value.strip().lower()
            if key in _GRIPPER_ALIASES:
                return _GRIPPER_ALIASES[key]
        shown = value.item() if isinstance(value, np.generic) else value  # 'grab', not np.str_('grab')
        raise DataError(f"{field_name}: unknown gripper state {shown!r}; expected one of open, closed, holding")

    @property
    def label(self) -> str:
        return self.name.lower()


_GRIPPER_ALIASES = {
    "open": Gripper.OPEN,
    "closed": Gripper.CLOSED,
    "close": Gripper.CLOSED,
    "holding": Gripper.HOLDING,
    "hold": Gripper.HOLDING,
}


def _finite_array(value: Any, shape: tuple[int | None, ...], field_name: str, dtype: Any = np.float64) -> np.ndarray:
    try:
        arr = np.array(value, dtype=dtype)  # a copy: never alias (or freeze) the caller's array
    except (TypeError, ValueError) as exc:
        raise DataError(f"{field_name}: not numeric ({exc})") from None
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        want = "×".join("N" if s is None else str(s) for s in shape)
        raise DataError(f"{field_name}: shape {arr.shape} is not {want}")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{field_name}: contains NaN or infinite values")
    return arr


def _unit_quaternions(q: np.ndarray, field_name: str, indexed: bool = True) -> np.ndarray:
    norms = np.linalg.norm(q, axis=-1)
    bad = np.nonzero(np.abs(norms - 1.0) > QUATERNION_TOLERANCE)[0]
    if bad.size:
        i = int(bad[0])
        where = f"{field_name}[{i}]" if indexed else field_name
        raise DataError(f"{where}: quaternion norm {norms[i]:.6g} is not 1 (unit quaternion in xyzw order expected)")
    # leave rows already unit to rounding untouched, so normalising is idempotent (to_dicts round-trips exactly)
    scale = np.where(np.abs(norms - 1.0) <= _UNIT_EXACT, 1.0, norms)
    return q / scale[..., None]


@dataclass(frozen=True)
class Waypoint:
    """One waypoint: gripper state, position (m) and orientation (xyzw) in the part frame."""

    gripper: Gripper
    position: np.ndarray
    orientation: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "gripper", Gripper.parse(self.gripper, "waypoint.gripper"))
        object.__setattr__(self, "position", _finite_array(self.position, (3,), "waypoint.position"))
        q = _finite_array(self.orientation, (4,), "waypoint.orientation")
        object.__setattr__(self, "orientation", _unit_quaternions(q[None], "waypoint.orientation", indexed=False)[0])


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sequence of waypoints, stored as arrays: ``gripper`` (n,) int8, ``positions`` (n,3), ``orientations`` (n,4)."""

    gripper: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray

    def __post_init__(self) -> None:
        raw = self.positions
        if (isinstance(raw, list | tuple) and not raw) or (isinstance(raw, np.ndarray) and raw.size == 0):
            raise DataError("trajectory: has no waypoints (at least one is required)")
        pos = _finite_array(self.positions, (None, 3), "trajectory.positions")
        n = pos.shape[0]
        if n == 0:
            raise DataError("trajectory: has no waypoints (at least one is required)")
        quat = _finite_array(self.orientations, (n, 4), "trajectory.orientations")
        quat = _unit_quaternions(quat, "trajectory.orientations")
        grip = np.asarray(self.gripper)
        if grip.shape != (n,):
            raise DataError(f"trajectory.gripper: shape {grip.shape} does not match {n} waypoints")
        if grip.dtype.kind not in "iu":
            grip = np.array([Gripper.parse(g, f"trajectory.gripper[{i}]") for i, g in enumerate(grip)], np.int8)
        elif grip.size and (grip.min() < 0 or grip.max() > 2):
            i = int(np.nonzero((grip < 0) | (grip > 2))[0][0])
            raise DataError(f"trajectory.gripper[{i}]: unknown gripper state {int(grip[i])}; expected 0, 1 or 2")
        for name, arr in (("gripper", grip.astype(np.int8)), ("positions", pos), ("orientations", quat)):
            arr = np.ascontiguousarray(arr)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def from_waypoints(cls, waypoints: Iterable[Waypoint | dict[str, Any]]) -> Trajectory:
        """Build from :class:`Waypoint` objects or dicts with ``gripper``, ``position``, ``orientation``."""
        wps = [w if isinstance(w, Waypoint) else _waypoint_from_dict(w, i) for i, w in enumerate(waypoints)]
        if not wps:
            raise DataError("trajectory: has no waypoints (at least one is required)")
        return cls(
            gripper=np.array([int(w.gripper) for w in wps], np.int8),
            positions=np.stack([w.position for w in wps]),
            orientations=np.stack([w.orientation for w in wps]),
        )

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @property
    def waypoints(self) -> list[Waypoint]:
        return [
            Waypoint(Gripper(int(g)), p, q)
            for g, p, q in zip(self.gripper, self.positions, self.orientations, strict=True)
        ]

    def to_dicts(self) -> list[dict[str, Any]]:
        """JSON-friendly list of waypoints (the same shape as the data pack's ``waypoints``)."""
        return [
            {"gripper": Gripper(int(g)).label, "position": p.tolist(), "orientation": q.tolist()}
            for g, p, q in zip(self.gripper, self.positions, self.orientations, strict=True)
        ]

    def fingerprint(self) -> bytes:
        """Bytes that identify the trajectory exactly (for cache keys)."""
        return self.gripper.tobytes() + self.positions.tobytes() + self.orientations.tobytes()


def _waypoint_from_dict(d: dict[str, Any], i: int) -> Waypoint:
    try:
        return Waypoint(Gripper.parse(d["gripper"], f"waypoint[{i}].gripper"), d["position"], d["orientation"])
    except KeyError as exc:
        raise DataError(f"waypoint[{i}]: missing field {exc.args[0]!r}") from None
    except DataError as exc:
        msg = str(exc)
        raise DataError(msg.replace("waypoint.", f"waypoint[{i}].", 1)) from None


def _frame(value: Any, field_name: str) -> np.ndarray:
    T = _finite_array(value, (4, 4), field_name)
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise DataError(f"{field_name}: last row must be [0, 0, 0, 1]")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise DataError(f"{field_name}: rotation block is not a proper rotation matrix")
    return T


@dataclass(frozen=True, eq=False)
class Part:
    """An object part: its point cloud in the part frame and the frame ``T_scene_part`` (4×4)."""

    name: str
    points: np.ndarray
    frame: np.ndarray = field(default_factory=lambda: np.eye(4))
    colors: np.ndarray | None = None
    category: str | None = None  # e.g. "knob", "lever" (synthetic ground truth; unknown on the real pack)

    def __post_init__(self) -> None:
        pts = _finite_array(self.points, (None, 3), f"part[{self.name}].points", np.float32)
        if pts.shape[0] == 0:
            raise DataError(f"part[{self.name}].points: empty point cloud")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "frame", _frame(self.frame, f"part[{self.name}].frame"))
        if self.colors is not None:
            object.__setattr__(
                self, "colors", _finite_array(self.colors, (pts.shape[0], 3), f"part[{self.name}].colors", np.float32)
            )


@dataclass(frozen=True)
class Instruction:
    """A natural-language instruction. ``tokens`` is the bag of words' source: derived from ``text`` when
    given, or supplied directly when only a bag of words is known (the real pack's 53 text-less pairs)."""

    text: str | None
    tokens: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        from dme.language import tokenize  # local: language imports nothing from here

        if self.text is not None:
            if not isinstance(self.text, str):
                raise DataError(f"instruction.text: expected a string, got {type(self.text).__name__}")
            if not self.text.strip():
                raise DataError("instruction.text: empty instruction")
            if not self.tokens:
                object.__setattr__(self, "tokens", tuple(tokenize(self.text)))
        if isinstance(self.tokens, str):
            raise DataError("instruction.tokens: expected a sequence of words, got a string")
        if not self.tokens:
            raise DataError("instruction: neither text nor tokens given")
        if not all(isinstance(t, str) and t for t in self.tokens):
            raise DataError("instruction.tokens: every token must be a non-empty string")
        object.__setattr__(self, "tokens", tuple(self.tokens))


@dataclass(frozen=True)
class Manual:
    """An appliance manual: ordered steps, each the id of a (part, instruction) pair."""

    manual_id: str
    object_id: str
    steps: tuple[int, ...]

    def __post_init__(self) -> None:
        if not self.steps:
            raise DataError(f"manual[{self.manual_id}].steps: a manual needs at least one step")


@dataclass(frozen=True, eq=False)
class Scene:
    """A full scene point cloud (sensor frame) with ground-truth part labels.

    ``labels[i]`` is the index into ``part_names`` of the part point i belongs to, or -1 for the appliance
    body and -2 for background (wall, table). ``sensor_origin`` is the camera position in the scene frame.
    """

    object_id: str
    points: np.ndarray
    labels: np.ndarray
    part_names: tuple[str, ...]
    sensor_origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    colors: np.ndarray | None = None
    kind: str = ""  # e.g. "toaster"

    def __post_init__(self) -> None:
        pts = _finite_array(self.points, (None, 3), f"scene[{self.object_id}].points", np.float32)
        if pts.shape[0] == 0:
            raise DataError(f"scene[{self.object_id}].points: empty point cloud")
        lab = np.asarray(self.labels)
        if lab.shape != (pts.shape[0],) or lab.dtype.kind not in "iu":
            raise DataError(f"scene[{self.object_id}].labels: need one integer label per point")
        if lab.size and (lab.min() < -2 or lab.max() >= len(self.part_names)):
            raise DataError(f"scene[{self.object_id}].labels: label out of range")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "labels", lab.astype(np.int32))
        object.__setattr__(
            self, "sensor_origin", _finite_array(self.sensor_origin, (3,), f"scene[{self.object_id}].sensor_origin")
        )
        if self.colors is not None:
            object.__setattr__(
                self,
                "colors",
                _finite_array(self.colors, (pts.shape[0], 3), f"scene[{self.object_id}].colors", np.float32),
            )


@dataclass(frozen=True, eq=False)
class Pair:
    """One (part point cloud, instruction) pair: the unit the paper evaluates ("per instruction").

    ``grid`` is a precomputed 10³ occupancy grid (2.5 cm cells) where the dataset ships one (the real pack);
    otherwise it is computed from ``part.points``. ``motion`` is a ground-truth motion label for plots.
    """

    pair_id: int
    object_id: str
    instruction: Instruction
    part: Part | None = None
    grid: np.ndarray | None = None
    part_name: str | None = None
    motion: str | None = None

    def __post_init__(self) -> None:
        if self.part is None and self.grid is None:
            raise DataError(f"pair[{self.pair_id}]: needs a part point cloud or a precomputed grid")
        if self.grid is not None:
            object.__setattr__(
                self, "grid", _finite_array(self.grid, (10, 10, 10), f"pair[{self.pair_id}].grid", np.float32)
            )


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A demonstrated trajectory for a pair, in the part frame. ``expert`` marks the held-out expert demo."""

    demo_id: str
    pair_id: int
    trajectory: Trajectory
    expert: bool = False


def check_unique(ids: Sequence[Any], what: str) -> None:
    seen: set[Any] = set()
    for i in ids:
        if i in seen:
            raise DataError(f"{what}: duplicate id {i!r}")
        seen.add(i)
