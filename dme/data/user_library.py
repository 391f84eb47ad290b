"""A user's own demonstrations as a dataset: the ``dme-library`` directory format (docs/library-format.md).

    from dme.data.user_library import load_user_library
    ds = load_user_library("my_library")           # = load_dataset("user-library", path="my_library")
    dme build-index --library my_library --checkpoint dme/weights/default --out artifacts/mine

A library is one directory: ``library.json`` (format name and version, units, optional defaults), a
demonstrations file (``demos.jsonl``, one JSON object a line, or ``demos.json``, a list) and the point clouds the
demonstrations name (PLY, PCD, XYZ or ``.npy``, read with :func:`dme.geometry.pointcloud_io.load_point_cloud`). Each
record is checked against the JSON Schemas shipped in ``dme/data/schemas/`` (``library.schema.json``,
``demo.schema.json``), then semantically (files inside the directory and readable, enough part points, finite
values, unit quaternions, indices in range, rigid frames, unique ids). Every problem found is reported at once in
one :class:`LibraryFormatError` whose lines name the file, the line and the field, e.g.
``demos.jsonl line 3: trajectory.waypoints[2].gripper: 'shut' is not one of ['open', 'closed', 'holding']``.

Each demonstration becomes one crowd :class:`~dme.data.types.Demonstration` (its first instruction's pair) and
one :class:`~dme.data.types.Pair` per instruction, all on the same part, so the segment database learns every
phrasing while the trajectory library holds each trajectory once. All objects are in fold 1 (a library is served,
not cross-validated).

Run the tests: ``pytest tests/data/test_user_library_format.py``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import QUATERNION_TOLERANCE, DataError, Demonstration, Instruction, Pair, Part, Trajectory

FORMAT_NAME = "dme-library"
FORMAT_VERSION = 1
LIBRARY_FILE = "library.json"
DEMO_FILES = ("demos.jsonl", "demos.json")
DEFAULT_MIN_PART_POINTS = 50
MAX_ERRORS = 50  # errors listed before the rest are counted only
PART_OFFSET_WARN_M = 0.3  # a part cloud centred farther than this from its frame's origin: likely not in its part frame
TRAJECTORY_OFFSET_WARN_M = 1.0  # a waypoint farther than this from the part: likely another frame or unit
GRIPPER_CODES = {"open": 0, "closed": 1, "holding": 2}
SCHEMA_DIR = Path(__file__).with_name("schemas")


class LibraryFormatError(DataError):
    """A library directory that cannot be used; ``errors`` lists every problem, each naming its file and field."""

    def __init__(self, root: Path, errors: list[str], more: int = 0) -> None:
        self.root = root
        self.errors = errors
        tail = f"\n  ... and {more} more" if more else ""
        n = len(errors) + more
        super().__init__(
            f"library {root}: {n} problem{'s' if n != 1 else ''} (docs/library-format.md):\n  "
            + "\n  ".join(errors)
            + tail
        )


@cache
def schema(name: str) -> dict[str, Any]:
    """A shipped JSON Schema: ``library`` or ``demo`` (``dme/data/schemas/<name>.schema.json``)."""
    text = (SCHEMA_DIR / f"{name}.schema.json").read_text(encoding="utf-8")  # package data (pyproject.toml)
    return json.loads(text)


@cache
def _validator(name: str) -> Any:
    from jsonschema import Draft202012Validator

    s = schema(name)
    Draft202012Validator.check_schema(s)
    return Draft202012Validator(s)


def field_path(parts: Any) -> str:
    """``['trajectory', 'waypoints', 2, 'gripper']`` → ``trajectory.waypoints[2].gripper``."""
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _describe(err: Any) -> str:
    """One jsonschema error as ``field: what is wrong`` (required fields named as the field itself)."""
    path = list(err.absolute_path)
    if err.validator == "required" and isinstance(err.instance, dict):
        missing = [k for k in err.validator_value if k not in err.instance]
        if missing:
            return f"{field_path([*path, missing[0]])}: required field missing"
    message = err.schema.get("x-error") if err.validator == "oneOf" else None
    where = field_path(path) or "record"
    return f"{where}: {message or err.message}"


def schema_errors(name: str, doc: Any) -> list[str]:
    """Every violation of the ``name`` schema by ``doc``, as ``field: message`` (sorted by field)."""
    errors = sorted(_validator(name).iter_errors(doc), key=lambda e: [str(p) for p in e.absolute_path])
    return [_describe(e) for e in errors]


@dataclass
class _Collector:
    root: Path
    errors: list[str] = field(default_factory=list)
    more: int = 0
    warnings: list[str] = field(default_factory=list)

    def add(self, where: str, message: str) -> None:
        if len(self.errors) < MAX_ERRORS:
            self.errors.append(f"{where}: {message}")
        else:
            self.more += 1

    def raise_if_any(self) -> None:
        if self.errors:
            raise LibraryFormatError(self.root, self.errors, self.more)


def _inside(root: Path, rel: str) -> Path | None:
    """``root / rel`` when it stays inside ``root`` (no absolute paths, no escaping ``..``), else None."""
    path = (root / rel).resolve()
    return path if path.is_relative_to(root.resolve()) else None


def _read_cloud(root: Path, rel: str, what: str, min_points: int) -> tuple[np.ndarray | None, str | None]:
    """(points, None) or (None, the error) for the point-cloud file ``rel`` (field ``what``)."""
    from dme.geometry.pointcloud_io import PointCloudError, load_point_cloud

    path = _inside(root, rel)
    if path is None:
        return None, f"{what}: {rel!r} points outside the library directory; use a path relative to it"
    if not path.is_file():
        return None, f"{what}: file {rel} does not exist"
    try:
        cloud = load_point_cloud(path)
    except PointCloudError as exc:
        return None, f"{what}: {rel}: {exc}"
    if min_points and len(cloud) < min_points:
        return None, (
            f"{what}: {rel} has {len(cloud)} points; a part needs at least {min_points} (defaults.min_part_points)"
        )
    return cloud.points, None


def _frame(value: Any, what: str) -> tuple[np.ndarray | None, str | None]:
    try:
        return Part("frame", np.zeros((1, 3)), np.asarray(value, np.float64)).frame, None
    except DataError as exc:
        return None, f"{what}: {str(exc).split(': ', 1)[-1]}"


@dataclass(frozen=True, eq=False)
class _Demo:
    """A checked record: where it was, its part and its trajectory in the part frame."""

    where: str
    demo_id: str
    object_id: str
    part: Part
    part_key: str  # what the part's cloud came from (file, or scene + indices), to find conflicting names
    instructions: tuple[str, ...]
    trajectory: Trajectory


def _check_demo(
    doc: dict[str, Any], where: str, root: Path, defaults: dict[str, Any], out: _Collector, clouds: dict[str, Any]
) -> _Demo | None:
    """Semantic checks of one schema-valid record (errors go to ``out``); the record, or None when it failed."""
    from dme.trajectory import transform_inverse

    before = len(out.errors) + out.more
    min_points = int(defaults.get("min_part_points", DEFAULT_MIN_PART_POINTS))
    spec = doc["part"]
    T: np.ndarray | None = None
    if "frame" in spec:
        T, err = _frame(spec["frame"], "part.frame")
        if err:
            out.add(where, err)
    points: np.ndarray | None = None
    if "file" in spec:
        key = spec["file"]
        if key not in clouds:
            clouds[key] = _read_cloud(root, key, "part.file", min_points)
        points, err = clouds[key]
        if err:
            out.add(where, err)
        default_name = Path(key).stem
    else:
        key_scene = spec["scene"]
        if key_scene not in clouds:
            clouds[key_scene] = _read_cloud(root, key_scene, "part.scene", 0)
        scene, err = clouds[key_scene]
        if err:
            out.add(where, err)
        idx = spec["indices"]
        key = f"{key_scene}#{json.dumps(idx)}"
        if isinstance(idx, str):
            path = _inside(root, idx)
            if path is None or not path.is_file():
                out.add(where, f"part.indices: file {idx} does not exist or is outside the library directory")
                idx = None
            else:
                try:
                    idx = np.load(path, allow_pickle=False)
                except (OSError, ValueError) as exc:
                    out.add(where, f"part.indices: {idx} is not a readable .npy array ({exc})")
                    idx = None
        if idx is not None:
            arr = np.asarray(idx)
            if arr.ndim != 1 or arr.dtype.kind not in "iu" or arr.size == 0:
                out.add(where, f"part.indices: need a non-empty 1-D array of integers, got {arr.dtype} {arr.shape}")
            elif scene is not None:
                if arr.min() < 0 or arr.max() >= len(scene):
                    out.add(where, f"part.indices: index {int(arr.max())} out of range for {len(scene)} scene points")
                elif np.unique(arr).size != arr.size:
                    out.add(where, "part.indices: repeated indices")
                elif arr.size < min_points:
                    out.add(
                        where,
                        f"part.indices: {arr.size} points; a part needs at least {min_points} "
                        "(defaults.min_part_points)",
                    )
                elif T is not None:
                    points = ((scene[arr].astype(np.float64) - T[:3, 3]) @ T[:3, :3]).astype(np.float32)
        default_name = f"{Path(key_scene).stem}_part"
    name = spec.get("name", default_name)
    object_id = doc.get("object_id", defaults.get("object_id", "user"))

    wps = doc["trajectory"]["waypoints"]
    pos = np.array([w["position"] for w in wps], np.float64)
    quat = np.array([w["orientation"] for w in wps], np.float64)
    for i, w in enumerate(wps):
        for f in ("position", "orientation"):
            if not all(math.isfinite(v) for v in w[f]):
                out.add(where, f"trajectory.waypoints[{i}].{f}: contains NaN or infinite values")
        q = np.asarray(w["orientation"], np.float64)
        norm = float(np.linalg.norm(q))
        if math.isfinite(norm) and abs(norm - 1.0) > QUATERNION_TOLERANCE:
            out.add(
                where,
                f"trajectory.waypoints[{i}].orientation: quaternion norm {norm:.6g} is not 1 "
                "(a unit quaternion in xyzw order; normalise it)",
            )
    frame = doc["trajectory"].get("frame", defaults.get("trajectory_frame", "part"))
    if frame == "scene" and "frame" not in spec:
        out.add(where, "trajectory.frame: 'scene' needs part.frame (T_scene_part) to map the waypoints")
    if len(out.errors) + out.more > before or points is None:
        return None
    traj = Trajectory(np.array([GRIPPER_CODES[w["gripper"]] for w in wps], np.int8), pos, quat)
    if frame == "scene":
        assert T is not None
        traj = transform_inverse(traj, T)
    centre = points.mean(axis=0)
    if float(np.linalg.norm(centre)) > PART_OFFSET_WARN_M:
        out.warnings.append(
            f"{where}: part {name!r} is centred {np.linalg.norm(centre):.2f} m from its frame's origin; "
            "is the cloud in its part frame?"
        )
    far = float(np.linalg.norm(traj.positions - centre, axis=1).max())
    if far > TRAJECTORY_OFFSET_WARN_M:
        out.warnings.append(
            f"{where}: a waypoint is {far:.2f} m from the part; are the waypoints in metres and in the part frame?"
        )
    part = Part(name, points, T if T is not None else np.eye(4))
    return _Demo(where, doc["id"], object_id, part, key, tuple(doc["instructions"]), traj)


def _read_json(path: Path, what: str, out: _Collector) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        out.add(what, f"cannot read ({exc})")
    except json.JSONDecodeError as exc:
        out.add(what, f"not valid JSON ({exc})")
    return None


def _records(root: Path, name: str, out: _Collector) -> list[tuple[str, Any]]:
    """(where, parsed record) of every demonstration in the file ``name``."""
    path = root / name
    if name.endswith(".json"):
        doc = _read_json(path, name, out)
        if doc is None:
            return []
        if not isinstance(doc, list):
            out.add(name, f"expected a JSON list of demonstrations, got {type(doc).__name__}")
            return []
        return [(f"{name} item {i + 1}", d) for i, d in enumerate(doc)]
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        out.add(name, f"cannot read ({exc})")
        return []
    records = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            records.append((f"{name} line {n}", json.loads(line)))
        except json.JSONDecodeError as exc:
            out.add(f"{name} line {n}", f"not valid JSON ({exc.msg} at column {exc.colno})")
    return records


def read_library_header(root: Path | str) -> dict[str, Any]:
    """``library.json`` checked against its schema (raises :class:`LibraryFormatError`)."""
    root = Path(root)
    out = _Collector(root)
    if not root.is_dir():
        raise LibraryFormatError(root, [f"{root}: not a directory (a library is a directory with {LIBRARY_FILE})"])
    path = root / LIBRARY_FILE
    if not path.is_file():
        raise LibraryFormatError(root, [f"{LIBRARY_FILE}: missing (format, version and units are required)"])
    header = _read_json(path, LIBRARY_FILE, out)
    if header is not None:
        for e in schema_errors("library", header):
            out.add(LIBRARY_FILE, e)
    out.raise_if_any()
    return header


def load_user_library(path: str | Path, name: str | None = None) -> Dataset:
    """Read, check and convert the library directory ``path`` (see the module docstring). Warnings (a part far
    from its frame's origin, a waypoint far from its part) are in ``Dataset.extras["warnings"]``."""
    if path is None:
        raise DataError("dataset 'user-library' needs a directory (--library DIR or --data-path DIR)")
    root = Path(path)
    header = read_library_header(root)
    out = _Collector(root)
    demos_file = header.get("demos") or next((f for f in DEMO_FILES if (root / f).is_file()), DEMO_FILES[0])
    if not (root / demos_file).is_file():
        raise LibraryFormatError(root, [f"{demos_file}: missing (the demonstrations: {' or '.join(DEMO_FILES)})"])
    defaults = header.get("defaults", {})
    clouds: dict[str, Any] = {}
    demos: list[_Demo] = []
    first_seen: dict[str, str] = {}
    records = _records(root, demos_file, out)
    if not records and not out.errors:
        out.add(demos_file, "no demonstrations")
    for where, doc in records:
        problems = schema_errors("demo", doc)
        for e in problems:
            out.add(where, e)
        if isinstance(doc, dict) and isinstance(doc.get("id"), str):
            if doc["id"] in first_seen:
                out.add(where, f"id: {doc['id']!r} is already the id of {first_seen[doc['id']]}")
                continue
            first_seen[doc["id"]] = where
        if not problems:
            d = _check_demo(doc, where, root, defaults, out, clouds)
            if d is not None:
                demos.append(d)
    parts: dict[tuple[str, str], _Demo] = {}
    for d in demos:
        other = parts.setdefault((d.object_id, d.part.name), d)
        if other.part_key != d.part_key:
            out.add(
                d.where,
                f"part.name: {d.part.name!r} of object {d.object_id!r} is already the part of {other.where} "
                f"({other.part_key}); give this part another name",
            )
    out.raise_if_any()

    pairs: list[Pair] = []
    demonstrations: list[Demonstration] = []
    folds: dict[str, int] = {}
    for d in demos:
        folds[d.object_id] = 1
        part = parts[(d.object_id, d.part.name)].part  # one Part object per named part
        first = len(pairs)
        for text in d.instructions:
            pairs.append(Pair(len(pairs), d.object_id, Instruction(text), part=part, part_name=part.name))
        demonstrations.append(Demonstration(d.demo_id, first, d.trajectory))
    label = name or header.get("name") or root.resolve().name
    return Dataset(
        f"user-library:{label}",
        folds,
        pairs,
        demonstrations,
        description=header.get("description", f"user library {root}"),
        extras={
            "library_dir": str(root.resolve()),
            "format": f"{FORMAT_NAME}/{FORMAT_VERSION}",
            "demos_file": demos_file,
            "warnings": out.warnings,
        },
    )
