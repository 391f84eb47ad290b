"""Labelled single-view scene sets: the on-disk format of the real-asset scene benchmark.

A scene set is one directory::

    scenes.json            the manifest (below)
    <scene_id>.npz         points (N,3) float32, metres, world frame (z up); labels (N,) int16: 0 = no part
                           (background, body, clutter), k > 0 = part k of the scene; sensor_origin (3,) float64
    <scene_id>.png         a preview seen from the sensor, parts coloured

``scenes.json``::

    {"format": "dme-scene-set/1", "seed": 0, "source": "...", "scenes": [
      {"id": "short_cabinet-s0", "object": "short_cabinet", "split": "val" | "test",
       "file": "short_cabinet-s0.npz", "preview": "short_cabinet-s0.png",
       "joint_state": {"joint name": value, ...},
       "parts": [{"label": 1, "name": "top_drawer", "kind": "drawer", "n_visible": 2210}, ...],
       "instructions": [{"text": "open the top drawer", "part_label": 1, "motion": "pull"}, ...],
       "meta": {...}}]}                      optional: how the view was made (sensor pose, support, clutter, ...)

``motion`` is one of :data:`MOTION_KINDS`. Load with :func:`load_scene_set`; write with :func:`save_scene_set`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "dme-scene-set/1"
# What the gripper does to the part, as seen in the world frame (z up) and the part's outward normal:
#   press: in along the normal and back (a button); push / pull: the part moves away from / towards the user
#   (a drawer, a door pulled open by its handle); turn_cw / turn_ccw: rotation about the normal, seen facing the
#   part; lift / push_down: the part moves up / down (a lever, a faucet handle); slide: sideways in the part's
#   plane (a sliding window or door, a slider)
MOTION_KINDS = ("press", "push", "pull", "turn_cw", "turn_ccw", "lift", "push_down", "slide")
MIN_INSTRUCTION_POINTS = 150


@dataclass(frozen=True)
class ScenePart:
    label: int
    name: str
    kind: str
    n_visible: int


@dataclass(frozen=True)
class SceneInstruction:
    text: str
    part_label: int
    motion: str


@dataclass
class LabelledScene:
    id: str
    object: str
    split: str
    points: np.ndarray  # (N,3) float32, metres, world frame, z up
    labels: np.ndarray  # (N,) int16
    sensor_origin: np.ndarray  # (3,) float64
    parts: list[ScenePart]
    instructions: list[SceneInstruction]
    joint_state: dict[str, float] = field(default_factory=dict)
    preview: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)  # how the view was made (sensor pose, support, ...), JSON-able

    def part(self, label: int) -> ScenePart:
        for p in self.parts:
            if p.label == label:
                return p
        raise KeyError(f"scene {self.id}: no part with label {label}")

    def mask(self, label: int) -> np.ndarray:
        return self.labels == label


def _check(scene: LabelledScene) -> None:
    n = len(scene.points)
    if scene.points.shape != (n, 3) or scene.labels.shape != (n,):
        raise ValueError(f"scene {scene.id}: points {scene.points.shape} and labels {scene.labels.shape} disagree")
    if not np.isfinite(scene.points).all():
        raise ValueError(f"scene {scene.id}: points contain NaN or inf")
    labels = {p.label for p in scene.parts}
    for ins in scene.instructions:
        if ins.part_label not in labels:
            raise ValueError(f"scene {scene.id}: instruction {ins.text!r} names unknown part {ins.part_label}")
        if ins.motion not in MOTION_KINDS:
            raise ValueError(f"scene {scene.id}: motion {ins.motion!r} is not one of {MOTION_KINDS}")


def save_scene_set(
    directory: str | Path, scenes: Sequence[LabelledScene], seed: int, source: str, extra: dict[str, Any] | None = None
) -> Path:
    """Write ``scenes`` (their arrays and the manifest) to ``directory``; previews are written by the caller."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    records = []
    for s in scenes:
        _check(s)
        np.savez_compressed(
            d / f"{s.id}.npz",
            points=s.points.astype(np.float32),
            labels=s.labels.astype(np.int16),
            sensor_origin=np.asarray(s.sensor_origin, np.float64),
        )
        records.append(
            {
                "id": s.id,
                "object": s.object,
                "split": s.split,
                "file": f"{s.id}.npz",
                "preview": s.preview,
                "joint_state": {k: float(v) for k, v in s.joint_state.items()},
                "parts": [asdict(p) for p in s.parts],
                "instructions": [asdict(i) for i in s.instructions],
                **({"meta": s.meta} if s.meta else {}),
            }
        )
    manifest = {"format": FORMAT, "seed": int(seed), "source": source, **(extra or {}), "scenes": records}
    (d / "scenes.json").write_text(json.dumps(manifest, indent=1))
    return d / "scenes.json"


def load_scene_set(directory: str | Path, split: str | None = None) -> list[LabelledScene]:
    """The scenes of the set in ``directory`` (only those of ``split`` when given)."""
    d = Path(directory)
    path = d / "scenes.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not a scene set (no scenes.json); build one with `dme build-scenes`")
    manifest = json.loads(path.read_text())
    if manifest.get("format") != FORMAT:
        raise ValueError(f"{path}: format {manifest.get('format')!r}, expected {FORMAT!r}")
    out = []
    for r in manifest["scenes"]:
        if split is not None and r["split"] != split:
            continue
        with np.load(d / r["file"], allow_pickle=False) as z:
            scene = LabelledScene(
                id=r["id"],
                object=r["object"],
                split=r["split"],
                points=z["points"].astype(np.float32),
                labels=z["labels"].astype(np.int16),
                sensor_origin=z["sensor_origin"].astype(np.float64),
                parts=[ScenePart(**p) for p in r["parts"]],
                instructions=[SceneInstruction(**i) for i in r["instructions"]],
                joint_state=dict(r.get("joint_state", {})),
                preview=r.get("preview"),
                meta=dict(r.get("meta", {})),
            )
        _check(scene)
        out.append(scene)
    return out
