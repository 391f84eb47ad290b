"""The embedded default dataset: a deterministic, Robobarista-like synthetic generator.

    from dme.data.synthetic import SyntheticConfig, generate
    ds = generate(SyntheticConfig())                      # 115 objects, 244 pairs, 1,213 crowd demos (seed 0)
    ds = generate(SyntheticConfig(n_objects=15, points_per_scene=8000))   # small, for tests
    python -m dme.data.synthetic --n-objects 115          # summary, timing and DTW-MT statistics

Each object is an appliance (toaster, espresso machine, soda fountain, …; see ``shapes.KINDS``) made of boxes
and cylinders, standing on a table in front of a wall (or mounted on the wall), with 1–4 parts (knobs with a
horizontal / vertical bar or round, dials, buttons, levers, toaster sliders, handles, push bars, nozzles,
toggle / rocker switches) on its front, top, sides or the underside of an overhang.

Hard where the paper says the problem is hard: the same words need different motions depending on the part's
shape and orientation ("Turn the knob": the bar's angle decides the grasp roll and, left at 45°, the direction;
"Move the lever": raised levers go down, lowered ones come up; "Pull the handle to open the door": a vertical
handle swings the door sideways, a horizontal one drops it), and alike shapes need different motions that only
the words tell (clockwise / counter-clockwise, push knob / turn knob, a lever resting in the middle, rocker
switches, lid handles lifted or pressed, a button pressed or a slide switch slid up / down, a spout that a cup
is held under, a sprayer pulled out or a swivel spout swung aside). ``python -m dme.data.synthetic --baselines``
shows the gap quickly; the Table-I harness is ``dme evaluate --dataset synthetic --method all-baselines``.

Frames
------
* Scene frame: x to the user's right, y away from the user, z up, table top at z = 0 (metres). The sensor
  (``Scene.sensor_origin``) is 0.8–1.5 m from the appliance, in front of it, at a random elevation/azimuth.
* Part frame, ``Part.frame = T_scene_part``: origin at the part's mounting point (the centre of its footprint
  on the body surface); z = the outward normal of the mounting face; x = the face's horizontal axis (front
  and top: the user's right; right side: away from the user; left side: towards the user; underside of an
  overhang: the user's right); y = z × x. The part's own in-plane orientation (bar angle, handle direction)
  stays visible in the part frame. ``Part.points`` are exactly the scene points labelled with the part,
  mapped by ``inv(frame)`` (float32).
* Trajectories live in the part frame (``dme.data.types`` conventions); the gripper orientation's first axis
  is the approach (wrist → fingertips) direction, the second the finger-closing axis (see ``motions``).

Worlds
------
``SyntheticConfig(world="robobarista")`` (the default, dataset ``synthetic``) is the Table-I world above, byte
for byte. ``world="household"`` (dataset ``household``) is the household world of
:mod:`dme.data.synthetic.household`: drawers, hinged doors, stove knob rows, small buttons, mixer levers, taps,
spouts, sliding sashes, switches and kettle / pot handles on kitchen-size and table-top objects, worded by
:mod:`dme.data.synthetic.household_language` and seen by the RealSense-like ``sensor.REALSENSE`` view; a share
``old_share`` of its objects are the appliances above. ``Dataset.extras["motion_kinds"]`` maps every pair id to
its ``dme.data.scene_set.MOTION_KINDS`` kind (``motions.MOTION_KIND``; None for "hold a cup under the nozzle").

Determinism: every object and pair draws from its own ``numpy.random.default_rng([seed, index, …])``, so a
seed gives identical bytes (``Dataset.content_hash``) and the first k objects do not depend on ``n_objects``
(folds do, they are balanced over all objects).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dme.data.dataset import Dataset
from dme.data.synthetic.language import instruction_text, position_words
from dme.data.synthetic.motions import (
    MOTION_KIND,
    WRONG_KINDS,
    crowd_trajectory,
    expert_trajectory,
    motion_of,
    nominal_params,
)
from dme.data.synthetic.sensor import REALSENSE, SensorConfig, render, sensor_pose
from dme.data.synthetic.shapes import ObjectModel, make_object, random_kind
from dme.data.types import Demonstration, Instruction, Manual, Pair, Part, Scene

N_FOLDS = 5
WORLDS = ("robobarista", "household")
OTHER_PART_NEAR_M = 0.25  # household: a crowd demo on the wrong part picks one within this distance


@dataclass(frozen=True)
class SyntheticConfig:
    seed: int = 0
    n_objects: int = 115
    demos_per_pair: float = 5.0  # mean crowd demos per pair (2..9)
    points_per_scene: int = 30000
    wrong_demo_rate: float = 0.17  # share of crowd demos that are wrong
    with_scenes: bool = True  # keep full scenes in Dataset.scenes (parts are always built from them)
    min_part_points: int = 20  # a part seen with fewer points (after retries) is dropped from the object
    # (for small clouds the threshold is lowered to points_per_scene // 1500, at least 3; see min_points())

    def min_points(self) -> int:
        return max(3, min(self.min_part_points, self.points_per_scene // 1500))

    sensor: SensorConfig | None = None  # None: the world's sensor (Kinect-like; household: sensor.REALSENSE)
    world: str = "robobarista"  # "robobarista" (dataset synthetic, Table I) | "household" (dataset household)
    old_share: float = 0.2  # household: share of objects that are the robobarista world's appliances

    def __post_init__(self) -> None:
        if self.world not in WORLDS:
            raise ValueError(f"SyntheticConfig.world: unknown world {self.world!r}; choose one of {', '.join(WORLDS)}")
        if not 0.0 <= self.old_share <= 1.0:
            raise ValueError(f"SyntheticConfig.old_share: {self.old_share} is not in [0, 1]")
        if self.n_objects < 1 or self.points_per_scene < 100:
            raise ValueError("SyntheticConfig: need n_objects >= 1 and points_per_scene >= 100")

    @property
    def sensor_config(self) -> SensorConfig:
        if self.sensor is not None:
            return self.sensor
        return REALSENSE if self.world == "household" else SensorConfig()


def _view_object(rng: np.random.Generator, model: ObjectModel, cfg: SyntheticConfig) -> tuple[np.ndarray, ...]:
    mounts = {p.mount for p in model.parts}
    min_elev = 25.0 if ("top" in mounts) else 0.0
    az_bias = (25.0 if "right" in mounts else 0.0) - (25.0 if "left" in mounts else 0.0)
    prims = model.primitives()
    focus = model.body + [q for p in model.parts for q in p.world_prims()]
    best = None
    for _attempt in range(6):
        origin, R = sensor_pose(rng, model.center, cfg.sensor_config, min_elev, az_bias)
        view = render(rng, prims, focus, origin, R, cfg.points_per_scene, cfg.sensor_config, protect=len(model.parts))
        counts = np.bincount(view.labels[view.labels >= 0], minlength=len(model.parts))
        score = int(np.sum(counts >= cfg.min_points()))
        if best is None or score > best[0]:
            best = (score, view, counts)
        if score == len(model.parts):
            break
    assert best is not None
    _, view, counts = best
    return view.points, view.labels, view.origin, counts


def _manual_groups(rng: np.random.Generator, order: list[int]) -> list[list[int]]:
    n = len(order)
    if n == 1:
        return [order]
    if n == 2:
        return [order] if rng.random() < 0.75 else [[order[0]], [order[1]]]
    if n == 3:
        return [order] if rng.random() < 0.4 else [order[:2], order[2:]]
    return [order[:2], order[2:]] if rng.random() < 0.6 else [order[:3], order[3:]]


def generate(config: SyntheticConfig | None = None, progress: bool = False) -> Dataset:
    """Build the synthetic dataset for ``config`` (deterministic for a seed)."""
    cfg = config or SyntheticConfig()
    household = cfg.world == "household"
    if household:
        from dme.data.synthetic import household as hh
        from dme.data.synthetic.household_language import household_instruction, household_position
    seed = int(cfg.seed)
    pairs: list[Pair] = []
    crowd: list[Demonstration] = []
    experts: list[Demonstration] = []
    manuals: list[Manual] = []
    scenes: dict[str, Scene] = {}
    object_ids = [f"obj{i + 1:03d}" for i in range(cfg.n_objects)]
    t0 = time.time()
    for i, oid in enumerate(object_ids):
        orng = np.random.default_rng([seed, i, 1])
        kind = hh.random_kind(orng, cfg.old_share) if household else random_kind(orng)
        for redo in range(10):  # a new model when no part can be seen well enough
            vrng = np.random.default_rng([seed, i, 2, redo])
            if household:
                model = hh.make_household_object(orng, oid, kind)
                view, counts = hh.household_view(vrng, model, cfg.points_per_scene, cfg.sensor_config, cfg.min_points())
                points, labels, origin = view.points, view.labels, view.origin
            else:
                model = make_object(orng, oid, kind)
                points, labels, origin, counts = _view_object(vrng, model, cfg)
            keep = [k for k in range(len(model.parts)) if counts[k] >= cfg.min_points()]
            if keep:
                break
        if not keep:
            raise RuntimeError(f"synthetic: no visible part on {oid} ({kind}); raise points_per_scene")
        remap = np.full(len(model.parts) + 2, -1, np.int32)
        for new, old in enumerate(keep):
            remap[old + 2] = new
        remap[0] = -2  # background stays background
        labels = remap[labels + 2]
        parts = [model.parts[k] for k in keep]
        names = tuple(f"part_{j + 1}" for j in range(len(parts)))
        if cfg.with_scenes:
            scenes[oid] = Scene(oid, points, labels, names, origin, kind=kind)
        lrng = np.random.default_rng([seed, i, 3])
        descr = [(p.category if p.category != "slider" else "lever", p.mount, p.frame[:3, 3]) for p in parts]
        pair_of_part: list[int] = []
        object_pairs: list[tuple[int, object, str, dict[str, float]]] = []
        for j, part in enumerate(parts):
            if household and part.params.get("household"):
                motion = hh.household_motion(part, lrng) or motion_of(part, lrng)
                groups = [(hh.position_group(p), hh.position_of(p)) for p in parts]
                pos = household_position(lrng, groups, j)
                opens = None
                if "dir_sign" in part.params:
                    opens = ("right" in motion) == (part.params["dir_sign"] > 0)
                text = household_instruction(lrng, motion, part.category, kind, pos, part.tag, part.variant, opens)
            else:
                motion = motion_of(part, lrng)
                text = instruction_text(
                    lrng, motion, part.category, kind, position_words(descr, j), part.tag, part.variant
                )
            inv = np.linalg.inv(part.frame)
            sel = points[labels == j]
            local = sel @ inv[:3, :3].T + inv[:3, 3]
            pid = len(pairs)
            pairs.append(
                Pair(
                    pid,
                    oid,
                    Instruction(text),
                    Part(names[j], local, part.frame, category=part.category),
                    part_name=names[j],
                    motion=motion,
                )
            )
            pair_of_part.append(pid)
            object_pairs.append((pid, part, motion, nominal_params(part, motion, lrng)))
        for j, (pid, part, motion, P) in enumerate(object_pairs):
            experts.append(Demonstration(f"{oid}:{names[j]}:expert", pid, expert_trajectory(part, motion, P), True))
            drng = np.random.default_rng([seed, i, 4, j])
            n = int(np.clip(np.round(drng.normal(cfg.demos_per_pair, 1.3)), 2, 9))
            for k in range(n):
                wrong = None
                if drng.random() < cfg.wrong_demo_rate:
                    wrong = WRONG_KINDS[int(drng.integers(len(WRONG_KINDS)))]
                other = None
                if wrong == "other_part":
                    others = [x for x in object_pairs if x[0] != pid]
                    if household:  # a neighbouring part (the knob beside it), not one a metre away: a demo that
                        # far from its frame's origin would be a DTW-MT hub (docs/method.md section 1)
                        at = part.frame[:3, 3]
                        others = [x for x in others if np.linalg.norm(x[1].frame[:3, 3] - at) < OTHER_PART_NEAR_M]
                    if others:
                        o = others[int(drng.integers(len(others)))]
                        other = (o[1], o[2], o[3])
                    else:
                        wrong = "other_motion"
                traj = crowd_trajectory(part, motion, P, drng, wrong, other)  # type: ignore[arg-type]
                crowd.append(Demonstration(f"{oid}:{names[j]}:{k}", pid, traj))
        # manuals: nozzles (hold the cup) come first, then the other parts in order
        order = sorted(range(len(parts)), key=lambda j: (parts[j].category != "nozzle", j))
        for g, group in enumerate(_manual_groups(lrng, order)):
            manuals.append(Manual(f"{oid}:manual{g + 1}", oid, tuple(pair_of_part[j] for j in group)))
        if progress and (i + 1) % 20 == 0:
            label = "household" if household else "synthetic"
            print(f"{label}: {i + 1}/{cfg.n_objects} objects, {time.time() - t0:.1f} s", flush=True)
    frng = np.random.default_rng([seed, 99])
    perm = frng.permutation(cfg.n_objects)
    folds = {object_ids[int(o)]: int(r % N_FOLDS) + 1 for r, o in enumerate(perm)}
    name = "household" if household else "synthetic"
    what = "household objects" if household else "synthetic appliances"
    return Dataset(
        name=name,
        folds=folds,
        pairs=pairs,
        demos=crowd + experts,
        manuals=manuals,
        scenes=scenes,
        description=f"{what} (seed {seed}, {cfg.n_objects} objects, {cfg.points_per_scene} pts/scene)",
        extras={"world": cfg.world, "motion_kinds": {p.pair_id: MOTION_KIND.get(str(p.motion)) for p in pairs}},
    )


__all__ = ["WORLDS", "SensorConfig", "SyntheticConfig", "generate"]
