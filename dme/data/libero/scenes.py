"""Compose single-view scenes of the LIBERO appliances and build the real-asset scene benchmark.

One scene: an appliance at its true scale (metres) on a table or a counter in front of a wall, with optional
rigid LIBERO clutter beside it, in one articulation state (joint values from MuJoCo), seen once by the simulated
depth camera of :mod:`dme.sensing.depth_camera` from 0.6-1.2 m in front, 0.15-0.25 m to one side and 0.35-0.75 m
above the support, looking at the object with a few cm of jitter. The view is cropped to a box around the object
(10-20 cm margin; the table top and the wall stay). Part labels come from the object's bodies (see
:mod:`dme.data.libero.objects`); instructions whose part has fewer than ``MIN_INSTRUCTION_POINTS`` visible points
are dropped (the label stays). Every random choice comes from the seed, the object, the state and the view.

    from dme.data.libero.scenes import BuildConfig, build_scene_set
    build_scene_set("out/", ["short_cabinet"], BuildConfig(views=2, states=2), seed=0)

or ``dme build-scenes --out DIR``.
"""

from __future__ import annotations

import sys
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import open3d as o3d

from dme.data.libero.assets import CLUTTER_OBJECTS, PACKAGE, VERSION, ensure_object, object_wheels
from dme.data.libero.mjcf import ArticulatedModel, PosedGeom
from dme.data.libero.objects import OBJECTS, ObjectSpec, PartSpec
from dme.data.scene_set import (
    MIN_INSTRUCTION_POINTS,
    LabelledScene,
    SceneInstruction,
    ScenePart,
    save_scene_set,
)
from dme.sensing.depth_camera import DepthCameraConfig, DepthView, LabelledMesh, SensorPose, render_depth_view

CLUTTER_POOL = ("white_bowl", "red_ramekin", "alphabet_soup", "chocolate_pudding", "salad_dressing", "yellow_moka_pot")
SOURCE = "LIBERO assets (" + ", ".join(PACKAGE.format(n=n) for n in range(1, 6)) + f" {VERSION}, MIT) via MuJoCo"


@dataclass(frozen=True)
class BuildConfig:
    """What a benchmark build varies; lengths in metres."""

    views: int = 3  # sensor poses per articulation state
    states: int = 3  # articulation states per object (the first: everything closed)
    clutter: tuple[int, int] = (0, 2)  # clutter objects per scene, drawn uniformly in this range
    max_points: int = 150_000  # a view with more returns is subsampled (uniformly, seeded) to this many
    phrases_per_action: int = 3  # instructions drawn per part and applicable action (open / close)
    distance: tuple[float, float] = (0.6, 1.2)  # sensor in front of the object's front face
    side: tuple[float, float] = (0.15, 0.25)  # ... to one side (left or right)
    height: tuple[float, float] = (0.35, 0.75)  # ... above the support
    look_jitter: float = 0.03
    yaw_jitter_deg: float = 10.0  # the object's yaw on the support
    margin: tuple[float, float] = (0.10, 0.20)  # crop margin around the object
    # the D435's 1280x720 mode: at 0.6-1.2 m a table-top appliance and its margin get 30k-150k returns
    camera: DepthCameraConfig = field(default_factory=lambda: DepthCameraConfig(width=1280, height=720))

    def __post_init__(self) -> None:
        if self.views < 1 or self.states < 1:
            raise ValueError(f"BuildConfig: need views >= 1 and states >= 1, got {self.views}, {self.states}")
        if not 0 <= self.clutter[0] <= self.clutter[1] <= 2:
            raise ValueError(f"BuildConfig: clutter range {self.clutter} not within 0..2")


def _rng(seed: int, *keys: int | str) -> np.random.Generator:
    ints = [zlib.crc32(k.encode()) if isinstance(k, str) else int(k) for k in keys]
    return np.random.default_rng([int(seed), *ints])


def _yaw(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


GLASS_DROPOUT = 0.9  # glass (and any see-through material) loses most returns
MIRROR_DROPOUT = 0.35  # so does polished metal, less so
MIRROR_REFLECTANCE = 0.9


def _dropout(g: PosedGeom, spec: ObjectSpec) -> float:
    """The share of returns a geom loses to its material: glass most, mirror-like metal (chrome) a good part."""
    if g.material in spec.glass_materials or g.alpha < 0.5:
        return GLASS_DROPOUT
    return MIRROR_DROPOUT if g.reflectance >= MIRROR_REFLECTANCE else 0.0


def _box_mesh(lo: Sequence[float], hi: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    m = o3d.geometry.TriangleMesh.create_box(*np.subtract(hi, lo))
    m.translate(np.asarray(lo, np.float64))
    return np.asarray(m.vertices), np.asarray(m.triangles)


def joint_states(spec: ObjectSpec, n: int, seed: int) -> list[dict[str, float]]:
    """``n`` articulation states: the first all closed; a one-joint object then open and half-open; else a seeded
    mix of closed / half-open / open per joint with at least one joint not closed, each mix used once."""
    joints: dict[str, PartSpec] = {}
    for p in spec.parts:
        joints.setdefault(p.joint, p)
    out: list[dict[str, float]] = []
    for k in range(n):
        rng = _rng(seed, spec.name, "state", k)
        if k == 0:
            fracs = [0.0] * len(joints)
        elif len(joints) == 1 and k <= 2:
            fracs = [1.0 if k == 1 else 0.5]
        elif len(joints) == 1:
            fracs = [float(rng.uniform(0.2, 1.0))]
        else:
            earlier = [[round((st[j] - p.closed) / (p.open - p.closed), 6) for j, p in joints.items()] for st in out]
            for _ in range(50):  # not all closed, and (while there are unused mixes) not a state seen before
                fracs = [float(f) for f in rng.choice([0.0, 0.5, 1.0], size=len(joints), p=[0.35, 0.3, 0.35])]
                if any(fracs) and fracs not in earlier:
                    break
        out.append(
            {j: float(p.closed + f * (p.open - p.closed)) for (j, p), f in zip(joints.items(), fracs, strict=True)}
        )
    return out


@dataclass
class _Loaded:
    spec: ObjectSpec
    model: ArticulatedModel
    center: np.ndarray  # the closed object's bbox centre (x, y) and bottom (z), in MJCF coordinates
    closed_vertices: np.ndarray  # all its vertices when closed, in MJCF coordinates
    wheels: tuple[int, ...]


def draw_sensor_pose(
    rng: np.random.Generator, cfg: BuildConfig, rot: np.ndarray, lo: np.ndarray, hi: np.ndarray, top: float
) -> SensorPose:
    """A seeded sensor pose in front of an object whose closed bounding box is ``lo``–``hi`` (world frame, yawed by
    ``rot``) standing on a support at height ``top``: ``cfg.distance`` in front of its front face, ``cfg.side`` to a
    random side, ``cfg.height`` above the support, looking at its centre with ``cfg.look_jitter``."""
    front = rot @ np.array([0.0, -1.0, 0.0])
    lateral = rot @ np.array([1.0, 0.0, 0.0])
    centre = (lo + hi) / 2
    front_face = centre + front * (hi[1] - lo[1]) / 2
    side = float(rng.uniform(*cfg.side)) * (1.0 if rng.random() < 0.5 else -1.0)
    origin = front_face + front * float(rng.uniform(*cfg.distance)) + lateral * side
    origin[2] = top + float(rng.uniform(*cfg.height))
    return SensorPose(origin, centre + rng.normal(0.0, cfg.look_jitter, 3))


@dataclass
class SceneBuilder:
    """Loads objects (fetching their assets once) and renders scenes of them."""

    config: BuildConfig = field(default_factory=BuildConfig)
    cache: Path | None = None
    wheels_dir: Path | None = None
    _objects: dict[str, _Loaded] = field(default_factory=dict)
    _clutter: dict[str, list[PosedGeom]] = field(default_factory=dict)

    def load(self, name: str) -> _Loaded:
        if name not in self._objects:
            if name not in OBJECTS:
                raise ValueError(f"unknown benchmark object {name!r}; choose from {sorted(OBJECTS)}")
            spec = OBJECTS[name]
            model = ArticulatedModel.load(ensure_object(name, self.cache, self.wheels_dir))
            for p in spec.parts:
                if p.joint not in model.joints or model.joints[p.joint].body != p.body:
                    raise ValueError(
                        f"{name}: part {p.name} names joint {p.joint!r} of body {p.body!r}, not in the MJCF"
                    )
                j = model.joints[p.joint]
                for v in (p.closed, p.open):
                    if not j.lo <= v <= j.hi:
                        raise ValueError(f"{name}: part {p.name}: {v} outside {p.joint}'s range [{j.lo}, {j.hi}]")
            closed = np.concatenate([g.vertices for g in model.posed_geoms(joint_states(spec, 1, 0)[0])])
            lo, hi = closed.min(0), closed.max(0)
            center = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
            self._objects[name] = _Loaded(spec, model, center, closed, object_wheels(name))
        return self._objects[name]

    def clutter_geoms(self, name: str) -> list[PosedGeom]:
        if name not in self._clutter:
            if name not in CLUTTER_OBJECTS:
                raise ValueError(f"unknown clutter object {name!r}")
            self._clutter[name] = ArticulatedModel.load(ensure_object(name, self.cache, self.wheels_dir)).posed_geoms()
        return self._clutter[name]

    def scene(
        self, name: str, state: int, view: int, seed: int, joint_state: dict[str, float]
    ) -> tuple[LabelledScene, DepthView]:
        """One scene and its view (the pixels each point came from, for the preview)."""
        cfg = self.config
        obj = self.load(name)
        spec = obj.spec
        rng = _rng(seed, name, "view", state, view)
        geoms = obj.model.posed_geoms(joint_state)

        # placement: closed bbox centred at x = y = 0, bottom on the support, a small yaw
        counter = bool(rng.random() < 0.5)
        top = float(rng.uniform(0.88, 0.92) if counter else rng.uniform(0.72, 0.78))
        rot = _yaw(float(rng.uniform(-cfg.yaw_jitter_deg, cfg.yaw_jitter_deg)))
        shift = np.array([0.0, 0.0, top]) - rot @ obj.center

        meshes: list[LabelledMesh] = []
        labels_seen: dict[int, PartSpec] = {i + 1: p for i, p in enumerate(spec.parts)}
        obj_pts = []
        for g in geoms:
            v = g.vertices @ rot.T + shift
            obj_pts.append(v)
            dropout = _dropout(g, spec)
            meshes.append(LabelledMesh(v, g.triangles, spec.label_of(g), dropout=dropout))
        allv = np.concatenate(obj_pts)
        lo, hi = allv.min(0), allv.max(0)
        closed = obj.closed_vertices @ rot.T + shift
        closed_lo, closed_hi = closed.min(0), closed.max(0)

        # support (table or counter) and the wall behind
        wall_y = float(hi[1] + rng.uniform(0.02, 0.15))
        front_edge = float(lo[1] - rng.uniform(0.12, 0.35))
        sv, st = _box_mesh((-1.2, front_edge, top - 0.04), (1.2, wall_y, top))
        meshes.append(LabelledMesh(sv, st, 0))
        wv, wt = _box_mesh((-2.0, wall_y, 0.0), (2.0, wall_y + 0.05, 2.6))
        meshes.append(LabelledMesh(wv, wt, 0))

        # clutter beside the object, one per side at most, inside the crop margin where it fits
        margin = float(rng.uniform(*cfg.margin))
        clutter_names: list[str] = []
        n_clutter = int(rng.integers(cfg.clutter[0], cfg.clutter[1] + 1))
        sides = list(rng.permutation([-1.0, 1.0]))[:n_clutter]
        for side_sign, cname in zip(sides, rng.choice(CLUTTER_POOL, size=n_clutter, replace=False), strict=True):
            cg = self.clutter_geoms(str(cname))
            crot = _yaw(float(rng.uniform(0, 360)))
            cv = [g.vertices @ crot.T for g in cg]
            clo, chi = np.concatenate(cv).min(0), np.concatenate(cv).max(0)
            half_w = (chi[0] - clo[0]) / 2
            gap = float(rng.uniform(0.02, max(0.03, margin - 2 * half_w - 0.01)))
            cx = (hi[0] + gap + half_w) if side_sign > 0 else (lo[0] - gap - half_w)
            cy = float(rng.uniform(lo[1] + 0.02, hi[1] - 0.02)) if hi[1] - lo[1] > 0.04 else (lo[1] + hi[1]) / 2
            off = np.array([cx - (clo[0] + chi[0]) / 2, cy - (clo[1] + chi[1]) / 2, top - clo[2]])
            for g, v in zip(cg, cv, strict=True):
                meshes.append(LabelledMesh(v + off, g.triangles, 0))
            clutter_names.append(str(cname))

        # the sensor
        pose = draw_sensor_pose(rng, cfg, rot, closed_lo, closed_hi, top)
        full = render_depth_view(meshes, pose, cfg.camera, seed=int(rng.integers(2**31)))

        box_lo = np.array([lo[0] - margin, lo[1] - margin, top - 0.02])
        box_hi = np.array([hi[0] + margin, max(hi[1] + margin, wall_y + 0.02), hi[2] + margin])
        view_ = full.crop(box_lo, box_hi)
        n_before = len(view_.points)
        if n_before > cfg.max_points:
            keep = np.sort(rng.choice(n_before, size=cfg.max_points, replace=False))
            view_ = DepthView(
                view_.points[keep], view_.labels[keep], view_.pixels[keep], view_.sensor_origin, view_.image_size
            )

        counts = np.bincount(view_.labels, minlength=len(spec.parts) + 1)
        parts = [ScenePart(label, p.name, p.kind, int(counts[label])) for label, p in labels_seen.items()]
        instructions = self._instructions(spec, joint_state, counts, rng)
        sid = f"{name}-s{state}-v{view}"
        meta: dict[str, Any] = {
            "state": state,
            "view": view,
            "sensor_look_at": [float(x) for x in pose.look_at],
            "sensor_up": [0.0, 0.0, 1.0],
            "support": "counter" if counter else "table",
            "support_height": top,
            "wall_y": wall_y,
            "clutter": clutter_names,
            "crop_lo": [float(x) for x in box_lo],
            "crop_hi": [float(x) for x in box_hi],
            "n_returns_in_crop": int(n_before),
        }
        scene = LabelledScene(
            id=sid,
            object=name,
            split=spec.split,
            points=view_.points,
            labels=view_.labels.astype(np.int16),
            sensor_origin=view_.sensor_origin,
            parts=parts,
            instructions=instructions,
            joint_state=dict(joint_state),
            meta=meta,
        )
        return scene, view_

    def _instructions(
        self, spec: ObjectSpec, joint_state: dict[str, float], counts: np.ndarray, rng: np.random.Generator
    ) -> list[SceneInstruction]:
        out = []
        for i, p in enumerate(spec.parts):
            label = i + 1
            if counts[label] < MIN_INSTRUCTION_POINTS:
                continue
            frac = (joint_state[p.joint] - p.closed) / (p.open - p.closed)
            actions = []
            if frac < 0.95:
                actions.append(p.to_open)
            if frac > 0.05:
                actions.append(p.to_close)
            for a in actions:
                k = min(self.config.phrases_per_action, len(a.texts))
                for t in rng.choice(len(a.texts), size=k, replace=False):
                    out.append(SceneInstruction(a.texts[int(t)], label, a.motion))
        return out


def write_preview(scene: LabelledScene, view: DepthView, path: Path) -> None:
    """The view seen from the sensor: background grey by depth, parts coloured, a legend of part names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    h, w = view.image_size
    img = np.ones((h, w, 3))
    d = np.linalg.norm(view.points - view.sensor_origin, axis=1)
    shade = 0.85 - 0.5 * (d - d.min()) / max(np.ptp(d), 1e-6)
    rows, cols = view.pixels[:, 0], view.pixels[:, 1]
    img[rows, cols] = shade[:, None]
    cmap = plt.get_cmap("tab10")
    handles = []
    for p in scene.parts:
        m = view.labels == p.label
        colour = np.array(cmap((p.label - 1) % 10)[:3])
        img[rows[m], cols[m]] = colour * (0.6 + 0.4 * shade[m, None] / 0.85)
        handles.append(Patch(color=colour, label=f"{p.label} {p.name} ({p.n_visible})"))
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    fig, ax = plt.subplots(figsize=(8, 8 * (r1 - r0) / max(c1 - c0, 1) + 0.8))
    ax.imshow(img[r0:r1, c0:c1], interpolation="nearest")
    ax.set_axis_off()
    ax.set_title(f"{scene.id} ({len(scene.points)} points)", fontsize=9)
    ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def build_scene_set(
    out: str | Path,
    objects: Sequence[str],
    config: BuildConfig | None = None,
    seed: int = 0,
    cache: Path | None = None,
    wheels_dir: Path | None = None,
    previews: bool = True,
    log: Callable[[str], None] | None = None,
) -> list[LabelledScene]:
    """Build ``config.states`` x ``config.views`` scenes of each object into ``out`` (arrays, manifest, previews)."""
    config = config or BuildConfig()
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    unknown = [o for o in objects if o not in OBJECTS]
    if unknown or not objects:
        raise ValueError(f"objects {unknown or '(none)'}: choose from {sorted(OBJECTS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    builder = SceneBuilder(config, cache, wheels_dir)
    scenes: list[LabelledScene] = []
    n_total = len(objects) * config.states * config.views
    t0 = time.monotonic()
    for name in objects:
        spec = builder.load(name).spec
        for s, js in enumerate(joint_states(spec, config.states, seed)):
            for v in range(config.views):
                t = time.monotonic()
                scene, view = builder.scene(name, s, v, seed, js)
                if previews:
                    scene.preview = f"{scene.id}.png"
                    write_preview(scene, view, out / scene.preview)
                scenes.append(scene)
                vis = ", ".join(f"{p.name} {p.n_visible}" for p in scene.parts)
                log(
                    f"[{len(scenes)}/{n_total}] {scene.id}: {len(scene.points)} points, {len(scene.instructions)} "
                    f"instructions; visible: {vis} ({time.monotonic() - t:.1f} s)"
                )
    wheels = sorted({n for o in objects for n in object_wheels(o)} | ({2} if config.clutter[1] > 0 else set()))
    extra = {
        "intrinsics": config.camera.intrinsics(),
        "camera": asdict(config.camera),
        "build": {k: v for k, v in asdict(config).items() if k != "camera"},
        "wheels": [f"{PACKAGE.format(n=n)}=={VERSION}" for n in wheels],
        "min_instruction_points": MIN_INSTRUCTION_POINTS,
    }
    save_scene_set(out, scenes, seed=seed, source=SOURCE, extra=extra)
    log(f"wrote {len(scenes)} scenes to {out} in {time.monotonic() - t0:.1f} s")
    return scenes


def summarize(scenes: Sequence[LabelledScene]) -> str:
    """Per object: split, scenes, instructions, parts, points per scene (min / median / max)."""
    lines = ["object          split  scenes  instructions  parts  points min / median / max"]
    for name in dict.fromkeys(s.object for s in scenes):
        mine = [s for s in scenes if s.object == name]
        n = np.array([len(s.points) for s in mine])
        parts = ",".join(p.name for p in mine[0].parts)
        n_ins = sum(len(s.instructions) for s in mine)
        lines.append(
            f"{name:15s} {mine[0].split:5s} {len(mine):7d} {n_ins:13d}  {len(mine[0].parts):5d}  "
            f"{n.min()} / {int(np.median(n))} / {n.max()}   ({parts})"
        )
    n = np.array([len(s.points) for s in scenes])
    lines.append(
        f"all: {len(scenes)} scenes, {sum(len(s.instructions) for s in scenes)} instructions, points "
        f"{n.min()} / {int(np.median(n))} / {n.max()}"
    )
    return "\n".join(lines)
