"""Loader for the ORIGINAL Robobarista on-disk layout (``robobarista_dataset/dataset``, docs/method.md §4).

    from dme.data import load_dataset
    ds = load_dataset("robobarista", path="/data/robobarista_dataset/dataset")
    ds = load_robobarista_layout("tests/fixtures/robobarista_layout")      # the tiny test fixture

Layout read (as the public CJ/FR loaders read it):

* ``folds.json``: object dir → fold 1..5;
* ``objNNN/info.yaml``: key ``parts`` (list of part names, e.g. ``part_1``);
* ``objNNN/manual_*.yaml``: key ``steps`` = list of ``[part_name, instruction]``;
* ``objNNN/pointcloud_objNNN_<part>``: CSV without header, ``x,y,z[,r,g,b]`` in the part frame, colours 0–255;
* ``objNNN/user_input/*.yaml``: key ``entries`` = dict of entries with at least ``part`` and ``uuid``. The
  trajectory file is ``user_input/<uuid>`` when that exists (CJ's reading: the uuid is the file name, e.g.
  ``6bc6f045-…_1``); otherwise the files ``user_input/<uuid>_<k>`` (upload uuid + suffix) are used;
* trajectory files: one item per line, a quoted action ``"open"``, ``"close"``, ``"hold"`` (or ``"hold a b"``)
  or a list literal ``[x, y, z, qx, qy, qz, qw]``. An action sets the gripper state of the waypoints after it
  (parsed with :func:`ast.literal_eval`, never ``eval``).

Mapping onto the data model:

* one :class:`Pair` per distinct ``(object, part, instruction)`` of the manuals. Order: objects sorted, manual
  files sorted by name, steps in manual order; ``pair_id`` counts from 0 in that order. ``Pair.part`` is the
  CSV cloud (``frame`` = identity: the clouds are stored in the part frame and the scene pose is not on disk;
  ``colors`` scaled to 0–1), ``grid=None`` (computed from the points downstream);
* one :class:`Manual` per manual file (``manual_id`` = ``objNNN/<file stem>``, ``steps`` = pair ids);
* one crowd :class:`Demonstration` per trajectory file (``demo_id`` = the file name, as in the real pack);
  the file's entry names the part. When that part has several pairs (several instructions), the entry's
  optional ``instruction`` (text) or ``manual`` + ``step`` keys decide, else the file suffix ``_<k>`` read as
  the manual step number (what it is, per the data pack's README); if still ambiguous the first pair in pair
  order is taken and the demo is listed in ``extras["ambiguous_demos"]``;
* a gripper action after the last waypoint (``end_action``) is kept in ``extras["end_action"]`` and otherwise
  ignored, as in the real pack; a waypoint before any action is an error (the tool would call it "unknown");
* **extension, not in the known layout**: expert demonstrations in ``objNNN/expert/<part_name>`` (same
  trajectory format) for a part with one pair, or ``expert/<part_name>_<j>`` for the j-th (1-based, pair order)
  pair of a part with several. They become ``Demonstration(expert=True)`` with id ``objNNN/expert/<file>``.

Malformed files raise :class:`DataError` naming the file (and the line where there is one).
"""

from __future__ import annotations

import ast
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dme.data.dataset import Dataset
from dme.data.types import DataError, Demonstration, Gripper, Instruction, Manual, Pair, Part, Trajectory

NAME = "robobarista"
_ACTIONS = {"open": Gripper.OPEN, "close": Gripper.CLOSED, "hold": Gripper.HOLDING}


@dataclass(frozen=True)
class ParsedTrajectory:
    """A trajectory file: the waypoints with their gripper states, and a final action after the last one."""

    trajectory: Trajectory
    end_action: str | None


def parse_trajectory_file(path: Path) -> ParsedTrajectory:
    """Parse one trajectory file (see the module docstring); errors name the file and line."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read trajectory file ({exc})") from None
    state: Gripper | None = None
    pending_action: str | None = None
    waypoints: list[dict[str, Any]] = []
    for lineno, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line:
            continue
        try:
            item = ast.literal_eval(line)
        except (ValueError, SyntaxError, MemoryError, RecursionError):
            raise DataError(f"{path}:{lineno}: not a quoted action or a list literal: {line[:60]!r}") from None
        if isinstance(item, str):
            words = item.split()
            if not words or words[0].lower() not in _ACTIONS:
                raise DataError(f"{path}:{lineno}: unknown gripper action {item!r}; expected open, close or hold")
            if words[0].lower() != "hold" and len(words) > 1:
                raise DataError(f"{path}:{lineno}: action {item!r} takes no options")
            state = _ACTIONS[words[0].lower()]
            pending_action = state.label
            continue
        if not isinstance(item, list | tuple) or len(item) != 7:
            raise DataError(f"{path}:{lineno}: a waypoint must be a list [x, y, z, qx, qy, qz, qw]")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in item):
            raise DataError(f"{path}:{lineno}: waypoint values must be numbers")
        if state is None:
            raise DataError(f"{path}:{lineno}: waypoint before any gripper action (state unknown)")
        waypoints.append({"gripper": state, "position": list(item[:3]), "orientation": list(item[3:])})
        pending_action = None
    if not waypoints:
        raise DataError(f"{path}: trajectory file has no waypoints")
    try:
        traj = Trajectory.from_waypoints(waypoints)
    except DataError as exc:
        m = re.match(r"waypoint\[(\d+)\]", str(exc))
        where = f"{path}:{_waypoint_line(lines, int(m.group(1)))}" if m else str(path)
        raise DataError(f"{where}: {exc}") from None
    return ParsedTrajectory(traj, pending_action)


def _waypoint_line(lines: list[str], index: int) -> int:
    """1-based line number of the ``index``-th waypoint (list literal) in ``lines``."""
    seen = -1
    for lineno, raw in enumerate(lines, 1):
        if raw.strip().startswith("["):
            seen += 1
            if seen == index:
                return lineno
    return 0


def read_point_cloud(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """CSV ``x,y,z[,r,g,b]`` without header → points (n,3) float32 and colours (n,3) in 0–1 (or ``None``)."""
    if not path.is_file():
        raise DataError(f"{path}: point cloud file missing")
    rows: list[list[float]] = []
    with path.open(encoding="utf-8") as fh:
        for lineno, raw in enumerate(fh, 1):
            line = raw.strip()
            if not line:
                continue
            fields = line.split(",")
            if len(fields) not in (3, 6) or (rows and len(fields) != len(rows[0])):
                raise DataError(f"{path}:{lineno}: expected 3 or 6 comma-separated values (x,y,z[,r,g,b])")
            try:
                rows.append([float(v) for v in fields])
            except ValueError:
                raise DataError(f"{path}:{lineno}: non-numeric value in {line[:60]!r}") from None
    if not rows:
        raise DataError(f"{path}: empty point cloud")
    arr = np.asarray(rows, np.float64)
    if not np.all(np.isfinite(arr)):
        lineno = int(np.nonzero(~np.all(np.isfinite(arr), axis=1))[0][0]) + 1
        raise DataError(f"{path}: row {lineno}: NaN or infinite value")
    colors = None
    if arr.shape[1] == 6:
        rgb = arr[:, 3:]
        if rgb.min() < 0 or rgb.max() > 255:
            raise DataError(f"{path}: colours must lie in 0–255")
        colors = (rgb / 255.0).astype(np.float32)
    return arr[:, :3].astype(np.float32), colors


def _read_yaml(path: Path, key: str) -> Any:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.MarkedYAMLError as exc:
        line = exc.problem_mark.line + 1 if exc.problem_mark is not None else 0
        raise DataError(f"{path}:{line}: invalid YAML ({exc.problem})") from None
    except (OSError, yaml.YAMLError) as exc:
        raise DataError(f"{path}: cannot read YAML ({exc})") from None
    if not isinstance(data, dict) or key not in data:
        raise DataError(f"{path}: missing key {key!r}")
    return data[key]


def _read_folds(root: Path) -> dict[str, int]:
    path = root / "folds.json"
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc}); is {root} robobarista_dataset/dataset?") from None
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}:{exc.lineno}: invalid JSON ({exc.msg})") from None
    if not isinstance(raw, dict):
        raise DataError(f"{path}: expected an object mapping object dirs to folds")
    folds = {}
    for obj, f in raw.items():
        if not isinstance(f, int) or isinstance(f, bool) or f < 1:
            raise DataError(f"{path}: fold of {obj!r} must be a positive integer, got {f!r}")
        folds[str(obj)] = f
    return folds


def _step_suffix(name: str) -> int | None:
    m = re.search(r"_(\d+)$", name)
    return int(m.group(1)) if m else None


def load_robobarista_layout(path: str | Path) -> Dataset:
    """Load a dataset in the original Robobarista layout (see the module docstring)."""
    root = Path(path)
    folds = _read_folds(root)
    pairs: list[Pair] = []
    manuals: list[Manual] = []
    demos: list[Demonstration] = []
    experts: list[Demonstration] = []
    end_action: dict[str, str | None] = {}
    ambiguous: list[str] = []
    for obj in sorted(folds):
        obj_dir = root / obj
        if not obj_dir.is_dir():
            raise DataError(f"{obj_dir}: object directory listed in folds.json is missing")
        info_path = obj_dir / "info.yaml"
        parts_listed = _read_yaml(info_path, "parts")
        if not isinstance(parts_listed, list) or not all(isinstance(p, str) for p in parts_listed):
            raise DataError(f"{info_path}: 'parts' must be a list of part names")
        parts: dict[str, Part] = {}

        # --- manuals → pairs ---
        pair_of: dict[tuple[str, str], int] = {}
        step_pairs: dict[tuple[str, int], int] = {}  # (manual stem, 1-based step) → pair id
        for mpath in sorted(obj_dir.glob("manual_*.yaml")):
            steps = _read_yaml(mpath, "steps")
            if not isinstance(steps, list) or not steps:
                raise DataError(f"{mpath}: 'steps' must be a non-empty list of [part_name, instruction]")
            ids = []
            for k, step in enumerate(steps, 1):
                if not (isinstance(step, list | tuple) and len(step) == 2 and all(isinstance(s, str) for s in step)):
                    raise DataError(f"{mpath}: step {k} must be [part_name, instruction], got {step!r}")
                pname, text = step
                key = (pname, text)
                if key not in pair_of:
                    try:
                        instruction = Instruction(text)
                    except DataError as exc:
                        raise DataError(f"{mpath}: step {k}: {exc}") from None
                    pair_of[key] = len(pairs)
                    pairs.append(
                        Pair(
                            len(pairs),
                            obj,
                            instruction,
                            part=_part(obj_dir, obj, pname, parts_listed, parts, f"{mpath}: step {k}"),
                            part_name=pname,
                        )
                    )
                ids.append(pair_of[key])
                step_pairs[(mpath.stem, k)] = pair_of[key]
            manuals.append(Manual(f"{obj}/{mpath.stem}", obj, tuple(ids)))
        pairs_of_part: dict[str, list[int]] = {}
        for (pname, _), pid in sorted(pair_of.items(), key=lambda kv: kv[1]):
            pairs_of_part.setdefault(pname, []).append(pid)

        # --- user inputs → crowd demos ---
        ui_dir = obj_dir / "user_input"
        seen_files: dict[Path, str] = {}  # trajectory file → the part its first entry named
        for ypath in sorted(ui_dir.glob("*.yaml")) if ui_dir.is_dir() else []:
            entries = _read_yaml(ypath, "entries")
            if not isinstance(entries, dict):
                raise DataError(f"{ypath}: 'entries' must be a mapping")
            for ekey, entry in entries.items():
                where = f"{ypath}: entry {ekey!r}"
                if not isinstance(entry, dict) or "part" not in entry or "uuid" not in entry:
                    raise DataError(f"{where}: needs 'part' and 'uuid'")
                pname, uuid = str(entry["part"]), str(entry["uuid"])
                if pname not in pairs_of_part:
                    raise DataError(f"{where}: part {pname!r} has no instruction in {obj}'s manuals")
                files = [ui_dir / uuid] if (ui_dir / uuid).is_file() else sorted(ui_dir.glob(f"{glob_escape(uuid)}_*"))
                files = [f for f in files if f.is_file() and f.suffix != ".yaml"]
                if not files:
                    raise DataError(f"{where}: no trajectory file {ui_dir / uuid} (nor {uuid}_<k>)")
                for tpath in files:
                    if tpath in seen_files:
                        if seen_files[tpath] != pname:
                            raise DataError(f"{where}: {tpath.name} already claimed for part {seen_files[tpath]!r}")
                        continue
                    seen_files[tpath] = pname
                    pid = _pair_of_entry(entry, tpath.name, pairs_of_part[pname], step_pairs, pairs)
                    if pid is None:
                        pid = pairs_of_part[pname][0]
                        ambiguous.append(tpath.name)
                    parsed = parse_trajectory_file(tpath)
                    demos.append(Demonstration(tpath.name, pid, parsed.trajectory))
                    end_action[tpath.name] = parsed.end_action

        # --- extension: expert demos ---
        ex_dir = obj_dir / "expert"
        for epath in sorted(ex_dir.iterdir()) if ex_dir.is_dir() else []:
            if not epath.is_file():
                continue
            pid = _expert_pair(epath, pairs_of_part)
            parsed = parse_trajectory_file(epath)
            demo_id = f"{obj}/expert/{epath.name}"
            experts.append(Demonstration(demo_id, pid, parsed.trajectory, expert=True))
            end_action[demo_id] = parsed.end_action

    return Dataset(
        name=NAME,
        folds=folds,
        pairs=pairs,
        demos=demos + experts,
        manuals=manuals,
        description=f"Robobarista (original layout) from {root}",
        extras={"end_action": end_action, "ambiguous_demos": ambiguous, "root": str(root)},
    )


def _part(obj_dir: Path, obj: str, name: str, listed: list[str], cache: dict[str, Part], where: str) -> Part:
    """The object's part ``name`` (its CSV cloud read once)."""
    if name not in listed:
        raise DataError(f"{where}: part {name!r} is not in {obj}/info.yaml")
    if name not in cache:
        pts, colors = read_point_cloud(obj_dir / f"pointcloud_{obj}_{name}")
        cache[name] = Part(name=name, points=pts, colors=colors)
    return cache[name]


def glob_escape(s: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", s)


def _pair_of_entry(
    entry: dict[str, Any],
    file_name: str,
    candidates: list[int],
    step_pairs: dict[tuple[str, int], int],
    pairs: list[Pair],
) -> int | None:
    """The pair a user-input file belongs to, or ``None`` when it cannot be decided."""
    if len(candidates) == 1:
        return candidates[0]
    text = entry.get("instruction")
    if isinstance(text, str):
        hits = [p for p in candidates if pairs[p].instruction.text == text]
        if len(hits) == 1:
            return hits[0]
    manual, step = entry.get("manual"), entry.get("step")
    if manual is not None and step is not None:
        stem = Path(str(manual)).stem
        pid = step_pairs.get((stem if stem.startswith("manual_") else f"manual_{stem}", int(step)))
        if pid in candidates:
            return pid
    k = _step_suffix(file_name)
    if k is not None:
        hits = sorted({pid for (_, s), pid in step_pairs.items() if s == k and pid in candidates})
        if len(hits) == 1:
            return hits[0]
    return None


def _expert_pair(path: Path, pairs_of_part: dict[str, list[int]]) -> int:
    name = path.name
    if name in pairs_of_part:
        if len(pairs_of_part[name]) != 1:
            raise DataError(f"{path}: part {name!r} has {len(pairs_of_part[name])} pairs; name it {name}_<j>")
        return pairs_of_part[name][0]
    m = re.fullmatch(r"(.+)_(\d+)", name)
    if m and m.group(1) in pairs_of_part and 1 <= int(m.group(2)) <= len(pairs_of_part[m.group(1)]):
        return pairs_of_part[m.group(1)][int(m.group(2)) - 1]
    raise DataError(f"{path}: expert file must be named <part_name> or <part_name>_<j> of a part with instructions")
