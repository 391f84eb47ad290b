"""One closed-loop episode on a LIBERO appliance in MuJoCo: compose, observe, plan, execute, score by the physics.

An episode (:func:`draw_episode`, every choice from the seed and the episode's index): one appliance of
:data:`dme.data.libero.objects.OBJECTS` on a table or counter in front of a wall, yawed a few degrees, one part and
an action that makes sense in its articulation state (open from 0-20 % open, close from 80-100 %; the other joints
random), one of the action's instruction texts, and a sensor pose drawn as :mod:`dme.data.libero.scenes` draws
them. :class:`SimScene` compiles the appliance's MJCF with the support, the wall and the gripper of
:mod:`dme.sim.executor`. The appliance is mounted on the support (as LIBERO mounts its fixtures) or, with
``free_base``, stands free on it (a free joint, :data:`BASE_MASS_KG` added to its base, settled for
:data:`SETTLE_S` before the episode; the window and the faucet stay mounted, see :data:`MOUNTED`).
:meth:`SimScene.observe` renders the depth view of the initial state from the simulator (the visual geoms where
MuJoCo's kinematics put them) with :func:`dme.sensing.depth_camera.render_depth_view`.

A planner maps the episode (its view, its instruction; the expert also reads the ground truth) to a
:class:`Plan`: a scene-frame trajectory, optionally how wide to open the fingers, and, when it chose a segment,
the segment's point indices. :func:`run` executes the plan from the initial state and scores it BY THE
SIMULATOR'S STATE: success when the instructed joint moved the instructed way by at least :func:`threshold`
(slides 5 cm; hinges 30° for knobs and levers, 20° for doors) and the base neither moved more than
:data:`BASE_SHIFT_M` nor turned (tilted or spun) more than :data:`BASE_TURN_DEG`. A failure gets its first
failing stage: ``no plan``, ``knocked off base`` (the joint moved enough, the base too), ``wrong segment`` (chosen
segment IoU < 0.5), ``missed contact`` (no pad touched the instructed part's body), ``slip`` (a grasp that held lost its
contact while still closed), else ``wrong motion``.

Planners here: :func:`expert_plan` (grasps the part's handle / knob / grip from the true geometry and moves it along
its true joint); the artifact's retrieval and the blind baseline are in ``index_builder/sim_eval.py`` (the core does
not import the artifact).

    from dme.sim.episode import SceneBuilder, SimScene, draw_episode, expert_plan, run
    builder = SceneBuilder()
    ep = draw_episode(builder, "short_cabinet", index=0, seed=0)
    record = run(SimScene(builder, ep), expert_plan)

Run the tests: ``pytest tests/sim/test_episode.py``.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from dme.data.libero.mjcf import ArticulatedModel, PosedGeom, _patched_xml
from dme.data.libero.objects import ObjectSpec, PartSpec
from dme.data.libero.scenes import BuildConfig, SceneBuilder, _box_mesh, _dropout, _rng, _yaw, draw_sensor_pose
from dme.data.types import Gripper, Trajectory
from dme.sensing.depth_camera import DepthView, LabelledMesh, SensorPose, render_depth_view
from dme.sim.executor import MAX_HALF_OPENING, PAD_HALF, ExecutionLog, ExecutorConfig, add_gripper, execute

SLIDE_M = 0.05  # a drawer, sliding door or sash moved at least this far
HINGE_DOOR_DEG = 20.0
KNOB_DEG = 30.0  # knobs, dials, levers
IOU_OK = 0.5
STAGES = ("no plan", "wrong segment", "missed contact", "slip", "wrong motion", "knocked off base")
# appliances always fixed where they are installed; with ``free_base`` the others stand free on the support
MOUNTED = {"window": "in the wall", "faucet": "in the counter"}
BASE_MASS_KG = 5.0  # added to a free-standing appliance's base (the MJCF masses are those of its moving parts)
BASE_SHIFT_M = 0.02  # a free-standing base that moved more than this, or turned (tilt or spin) more than
BASE_TURN_DEG = 5.0  # BASE_TURN_DEG, was knocked off: the episode fails whatever its joint did
SETTLE_S = 0.5  # a free-standing appliance comes to rest on the support before the episode starts
__all__ = ["Episode", "Plan", "SceneBuilder", "SimScene", "draw_episode", "expert_plan", "run", "threshold"]


@dataclass(frozen=True)
class Episode:
    """Everything that was drawn for one episode (world frame: z up, the appliance's front towards -y)."""

    id: str
    object: str
    part: str  # the instructed part's name
    action: str  # "open" | "close"
    text: str
    motion: str
    joint_state: dict[str, float]
    yaw_deg: float
    support_height: float
    wall_gap: float
    sensor_origin: tuple[float, float, float]
    look_at: tuple[float, float, float]
    margin: float
    render_seed: int


@dataclass
class Plan:
    """A planner's answer: a scene-frame trajectory (None: nothing to do) and the segment it chose, if any."""

    trajectory: Trajectory | None
    segment: np.ndarray | None = None  # point indices into the episode's view
    info: dict[str, Any] = field(default_factory=dict)
    open_half_width: float | None = None  # how far each finger opens (m); None: the executor's setting


def threshold(spec: ObjectSpec, part: PartSpec, joint_kind: str) -> float:
    """How far (m or rad) the part's joint must move for success."""
    if joint_kind == "slide":
        return SLIDE_M
    kinds = {p.kind for p in spec.parts if p.joint == part.joint}
    return math.radians(HINGE_DOOR_DEG if "door" in kinds else KNOB_DEG)


def draw_episode(builder: SceneBuilder, name: str, index: int, seed: int) -> Episode:
    """The episode ``index`` of object ``name`` (deterministic in seed, name and index)."""
    obj = builder.load(name)
    spec = obj.spec
    rng = _rng(seed, name, "sim-episode", index)
    part = spec.parts[int(rng.integers(len(spec.parts)))]
    action = "open" if rng.random() < 0.5 else "close"
    state: dict[str, float] = {}
    for p in spec.parts:
        if p.joint in state:
            continue
        if p.joint == part.joint:
            frac = float(rng.uniform(0.0, 0.2) if action == "open" else rng.uniform(0.8, 1.0))
        else:
            frac = 0.0 if rng.random() < 0.6 else float(rng.uniform(0.0, 1.0))
        state[p.joint] = float(p.closed + frac * (p.open - p.closed))
    phrases = part.to_open if action == "open" else part.to_close
    text = str(phrases.texts[int(rng.integers(len(phrases.texts)))])
    cfg = builder.config
    counter = bool(rng.random() < 0.5)
    top = float(rng.uniform(0.88, 0.92) if counter else rng.uniform(0.72, 0.78))
    yaw = float(rng.uniform(-cfg.yaw_jitter_deg, cfg.yaw_jitter_deg))
    rot = _yaw(yaw)
    shift = np.array([0.0, 0.0, top]) - rot @ obj.center
    closed = obj.closed_vertices @ rot.T + shift
    lo, hi = closed.min(0), closed.max(0)
    pose = draw_sensor_pose(rng, cfg, rot, lo, hi, top)
    return Episode(
        id=f"{name}-e{index}",
        object=name,
        part=part.name,
        action=action,
        text=text,
        motion=phrases.motion,
        joint_state=state,
        yaw_deg=yaw,
        support_height=top,
        wall_gap=float(rng.uniform(0.10, 0.15)),
        sensor_origin=tuple(float(v) for v in pose.origin),  # type: ignore[arg-type]
        look_at=tuple(float(v) for v in pose.look_at),  # type: ignore[arg-type]
        margin=float(rng.uniform(*cfg.margin)),
        render_seed=int(rng.integers(2**31)),
    )


def _compose_xml(source_xml: str, mount_pos: np.ndarray, yaw_deg: float, top: float, wall_y: float, free: bool) -> str:
    root = ET.fromstring(source_xml)
    world = root.find("worldbody")
    assert world is not None
    a = math.radians(yaw_deg) / 2
    mount = ET.Element("body", name="dme_mount", pos=" ".join(f"{x:.6f}" for x in mount_pos))
    mount.set("quat", f"{math.cos(a):.8f} 0 0 {math.sin(a):.8f}")
    for child in list(world):
        world.remove(child)
        mount.append(child)
    world.append(mount)
    if free:
        mount.insert(0, ET.Element("freejoint", name="dme_mount_free"))
        mount.insert(0, ET.Element("inertial", pos="0 0 0", mass=str(BASE_MASS_KG), diaginertia="0.05 0.05 0.05"))
    support = ET.SubElement(world, "body", name="dme_support")
    ET.SubElement(support, "geom", name="dme_table", type="box", pos=f"0 0 {top - 0.02}", size="1.2 1.2 0.02")
    ET.SubElement(support, "geom", name="dme_wall", type="box", pos=f"0 {wall_y + 0.025} 1.3", size="2 0.025 1.3")
    for g in support:
        g.set("group", "3")
        g.set("solref", "0.002 1")
        g.set("solimp", "0.99 0.999 0.0005")
    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(1, option)
    option.set("timestep", "0.002")
    option.set("integrator", "implicitfast")
    add_gripper(root)
    return ET.tostring(root, encoding="unicode")


class SimScene:
    """An episode's MuJoCo model and data, its initial state, its view and its ground truth."""

    def __init__(self, builder: SceneBuilder, episode: Episode, free_base: bool = False) -> None:
        obj = builder.load(episode.object)
        self.builder, self.episode, self.spec = builder, episode, obj.spec
        rot = _yaw(episode.yaw_deg)
        shift = np.array([0.0, 0.0, episode.support_height]) - rot @ obj.center
        closed = obj.closed_vertices @ rot.T + shift
        self.wall_y = float(closed.max(0)[1] + episode.wall_gap)
        path = obj.model.source
        self.free_base = free_base and episode.object not in MOUNTED
        xml = _compose_xml(
            _patched_xml(path), shift, episode.yaw_deg, episode.support_height, self.wall_y, self.free_base
        )
        fd, tmp = tempfile.mkstemp(suffix=".xml", prefix=f".{path.stem}-sim-", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(xml)
            self.model = mujoco.MjModel.from_xml_path(tmp)
        finally:
            os.unlink(tmp)
        self.data = mujoco.MjData(self.model)
        self.part = next(p for p in self.spec.parts if p.name == episode.part)
        self.label = 1 + self.spec.parts.index(self.part)
        self.jid = {j: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in episode.joint_state}
        jtype = self.model.jnt_type[self.jid[self.part.joint]]
        self.joint_kind = "slide" if jtype == mujoco.mjtJoint.mjJNT_SLIDE else "hinge"
        self._view: DepthView | None = None
        self._geoms: list[PosedGeom] | None = None
        # the initial state: joints at the drawn values, a free-standing base settled on the support, at rest
        mujoco.mj_resetData(self.model, self.data)
        for j, v in self.episode.joint_state.items():
            self.data.qpos[self.model.jnt_qposadr[self.jid[j]]] = v
        mujoco.mj_forward(self.model, self.data)
        self.mount = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "dme_mount")
        placed = (self.data.xpos[self.mount].copy(), self.data.xmat[self.mount].reshape(3, 3).copy())
        if self.free_base:
            for _ in range(round(SETTLE_S / self.model.opt.timestep)):
                mujoco.mj_step(self.model, self.data)
            self.data.qvel[:] = 0.0
        self._qpos0 = self.data.qpos.copy()
        self.reset()
        self.initial_joints = {j: self.joint_value(j) for j in self.jid}
        self.base_pos0 = self.data.xpos[self.mount].copy()
        self.base_rot0 = self.data.xmat[self.mount].reshape(3, 3).copy()
        # the rigid motion of the base while it settled (identity when mounted), for the rendered geometry
        R = self.base_rot0 @ placed[1].T
        self._settle = (R, self.base_pos0 - R @ placed[0])

    def reset(self) -> None:
        """Back to the episode's initial state (everything at rest, the gripper parked above)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._qpos0
        mujoco.mj_forward(self.model, self.data)

    def base_motion(self) -> tuple[float, float]:
        """How far (m) the appliance's base moved and by how much (degrees) it turned, any axis, since the initial
        state."""
        shift = float(np.linalg.norm(self.data.xpos[self.mount] - self.base_pos0))
        rel = self.data.xmat[self.mount].reshape(3, 3) @ self.base_rot0.T
        return shift, float(np.degrees(Rotation.from_matrix(rel).magnitude()))

    def joint_value(self, name: str) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.jid[name]]])

    def geoms(self) -> list[PosedGeom]:
        """The appliance's visual geoms in the initial state, world frame (the simulator's kinematics)."""
        if self._geoms is None:
            source = self.builder.load(self.episode.object).model.source
            am = ArticulatedModel(self.model, source)
            values = {j: float(np.clip(v, am.joints[j].lo, am.joints[j].hi)) for j, v in self.initial_joints.items()}
            R, t = self._settle
            self._geoms = [replace(g, vertices=g.vertices @ R.T + t) for g in am.posed_geoms(values)]
        return self._geoms

    def observe(self) -> DepthView:
        """The depth view of the initial state, cropped to the appliance and its margin (cached)."""
        if self._view is None:
            ep, cfg = self.episode, self.builder.config
            meshes, pts = [], []
            for g in self.geoms():
                pts.append(g.vertices)
                meshes.append(
                    LabelledMesh(g.vertices, g.triangles, self.spec.label_of(g), dropout=_dropout(g, self.spec))
                )
            allv = np.concatenate(pts)
            lo, hi = allv.min(0), allv.max(0)
            top = ep.support_height
            sv, st = _box_mesh((-1.2, float(lo[1]) - 0.3, top - 0.04), (1.2, self.wall_y, top))
            wv, wt = _box_mesh((-2.0, self.wall_y, 0.0), (2.0, self.wall_y + 0.05, 2.6))
            meshes += [LabelledMesh(sv, st, 0), LabelledMesh(wv, wt, 0)]
            full = render_depth_view(meshes, SensorPose(ep.sensor_origin, ep.look_at), cfg.camera, seed=ep.render_seed)
            m = ep.margin
            box_lo = np.array([lo[0] - m, lo[1] - m, top - 0.02])
            box_hi = np.array([hi[0] + m, max(hi[1] + m, self.wall_y + 0.02), hi[2] + m])
            view = full.crop(box_lo, box_hi)
            if len(view.points) > cfg.max_points:
                keep = np.sort(
                    _rng(ep.render_seed, "subsample").choice(len(view.points), cfg.max_points, replace=False)
                )
                view = DepthView(
                    view.points[keep], view.labels[keep], view.pixels[keep], view.sensor_origin, view.image_size
                )
            self._view = view
        return self._view

    def part_vertices(self, part: PartSpec) -> np.ndarray:
        label = 1 + self.spec.parts.index(part)
        v = [g.vertices for g in self.geoms() if self.spec.label_of(g) == label]
        if not v:
            raise ValueError(f"{self.episode.object}: part {part.name} has no visual geometry")
        return np.concatenate(v)

    def joint_axis(self) -> tuple[np.ndarray, np.ndarray]:
        """The instructed joint's anchor and unit axis in the world, initial state."""
        j = self.jid[self.part.joint]
        return self.data.xanchor[j].copy(), self.data.xaxis[j].copy()


def tool_frame(approach: np.ndarray, long_axis: np.ndarray) -> np.ndarray:
    """xyzw of the tool frame with x = ``approach`` and the fingers closing across ``long_axis``."""
    x = approach / np.linalg.norm(approach)
    y = np.cross(x, long_axis)
    if np.linalg.norm(y) < 1e-6:
        y = np.cross(x, [0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.cross(x, [1.0, 0.0, 0.0])
    y /= np.linalg.norm(y)
    return Rotation.from_matrix(np.stack([x, y, np.cross(x, y)], axis=1)).as_quat()


def _long_axis(vertices: np.ndarray, approach: np.ndarray) -> np.ndarray:
    v = vertices - vertices.mean(0)
    v = v - np.outer(v @ approach, approach)
    _, _, vt = np.linalg.svd(v, full_matrices=False)
    return vt[0]


def _protrusion(verts: np.ndarray, approach: np.ndarray, step: float = 0.001, limit: float = 0.03) -> float:
    """How far the frontmost feature (a handle, a knob) stands out along ``approach``: the depth at which the
    part's outline across the approach axis first widens by more than half (the face behind the feature)."""
    depth = verts @ approach
    d0 = depth.min()
    lateral = verts - np.outer(depth, approach)
    prev = None
    for t in np.arange(0.004, limit + step / 2, step):
        ext = float(np.linalg.norm(np.ptp(lateral[depth <= d0 + t], axis=0)))
        if prev is not None and ext > 1.5 * prev + 0.01:
            return float(t - step)
        prev = ext
    return limit


def expert_plan(sim: SimScene) -> Plan:
    """The ceiling: grasp the part's handle (or knob / grip) from its true geometry and move it along its true joint
    to the instructed end (slides: straight along the axis; hinges: an arc about the axis), then let go and back off."""
    spec, part = sim.spec, sim.part
    handle = next((p for p in spec.parts if p.joint == part.joint and p.handle_match is not None), None)
    grasp_part = handle if handle is not None else part
    verts = sim.part_vertices(grasp_part)
    anchor, axis = sim.joint_axis()
    if sim.joint_kind == "slide":
        approach = _yaw(sim.episode.yaw_deg) @ np.array([0.0, 1.0, 0.0])  # into the front face
    else:
        approach = np.array([0.0, 0.0, -1.0])  # from above
    depth = verts @ approach
    reach = _protrusion(verts, approach)
    feature = verts[depth <= depth.min() + reach]
    c = feature.mean(0) - approach * (feature.mean(0) @ approach - depth.min())  # on the feature's front
    # the pads overlap the feature by as much as it protrudes (their tips stop 2 mm short of what is behind it),
    # at most the pads' length less 5 mm (the palm stays clear of it)
    c = c + approach * (min(reach - 0.002, 2 * PAD_HALF[0] - 0.005) - PAD_HALF[0])
    q = tool_frame(approach, _long_axis(feature, approach))
    closing = Rotation.from_quat(q).as_matrix()[:, 1]
    half_height = float(np.ptp(feature @ closing)) / 2  # the feature's extent between the pads
    goal = part.open if sim.episode.action == "open" else part.closed
    delta = goal - sim.initial_joints[part.joint]
    pre = c - approach * 0.10
    poses: list[tuple[np.ndarray, np.ndarray, int]] = [
        (pre, q, Gripper.OPEN),
        (c, q, Gripper.OPEN),
        (c, q, Gripper.CLOSED),
    ]
    n = max(2, math.ceil(abs(delta) / (0.02 if sim.joint_kind == "slide" else math.radians(10))))
    for s in np.linspace(0, 1, n + 1)[1:]:
        if sim.joint_kind == "slide":
            poses.append((c + axis * delta * s, q, Gripper.HOLDING))
        else:
            r = Rotation.from_rotvec(axis * delta * s)
            poses.append((anchor + r.apply(c - anchor), (r * Rotation.from_quat(q)).as_quat(), Gripper.HOLDING))
    end_p, end_q, _ = poses[-1]
    end_approach = Rotation.from_quat(end_q).as_matrix()[:, 0]
    poses += [(end_p, end_q, Gripper.OPEN), (end_p - end_approach * 0.08, end_q, Gripper.OPEN)]
    traj = Trajectory(
        np.array([g for _, _, g in poses], np.int8),
        np.stack([p for p, _, _ in poses]),
        np.stack([r for _, r, _ in poses]),
    )
    width = float(np.clip(half_height + 0.008, 0.01, MAX_HALF_OPENING))  # 8 mm clear of it on each side
    return Plan(traj, info={"grasp_part": grasp_part.name, "protrusion_m": round(reach, 4)}, open_half_width=width)


def _iou(indices: np.ndarray, mask: np.ndarray) -> float:
    idx = np.unique(np.asarray(indices, np.int64))
    inter = int(np.count_nonzero(mask[idx]))
    union = int(idx.size + np.count_nonzero(mask) - inter)
    return inter / union if union else 0.0


def run(
    sim: SimScene,
    planner: Callable[[SimScene], Plan],
    config: ExecutorConfig | None = None,
    row: str = "",
    on_sample: Callable[[mujoco.MjData], None] | None = None,
) -> dict[str, Any]:
    """Plan, execute from the initial state and score one episode; the record (JSON-ready)."""
    ep = sim.episode
    t0 = time.perf_counter()
    sim.reset()
    view = sim.observe()
    t_obs = time.perf_counter()
    plan = planner(sim)
    t_plan = time.perf_counter()
    mask = view.labels == sim.label
    record: dict[str, Any] = {
        "episode": ep.id,
        "object": ep.object,
        "split": sim.spec.split,
        "instruction": ep.text,
        "action": ep.action,
        "motion": ep.motion,
        "part": ep.part,
        "part_kind": sim.part.kind,
        "joint": sim.part.joint,
        "joint_kind": sim.joint_kind,
        "row": row,
        "target_points": int(np.count_nonzero(mask)),
        "segment_iou": None if plan.segment is None else round(_iou(plan.segment, mask), 4),
        "plan": plan.info,
    }
    q0 = sim.joint_value(sim.part.joint)
    log: ExecutionLog | None = None
    if plan.trajectory is not None:
        sim.reset()
        cfg = config or ExecutorConfig()
        if plan.open_half_width is not None:
            cfg = replace(cfg, open_half_width=plan.open_half_width)
        log = execute(sim.model, sim.data, plan.trajectory, cfg, on_sample=on_sample)
    q1 = sim.joint_value(sim.part.joint)
    want = 1.0 if ep.action == "open" else -1.0
    moved = (q1 - q0) * float(np.sign(sim.part.open - sim.part.closed)) * want
    need = threshold(sim.spec, sim.part, sim.joint_kind)
    shift, turn = sim.base_motion()
    knocked = shift > BASE_SHIFT_M or turn > BASE_TURN_DEG
    success = bool(log is not None and moved >= need and not knocked)
    part_body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, sim.part.body)
    touched_part = bool(log is not None and part_body in log.touched_bodies)
    stage = None
    if not success:
        if log is None:
            stage = "no plan"
        elif moved >= need:
            stage = "knocked off base"
        elif record["segment_iou"] is not None and record["segment_iou"] < IOU_OK:
            stage = "wrong segment"
        elif not touched_part:
            stage = "missed contact"
        elif log.lost_contact_while_closed:
            stage = "slip"
        else:
            stage = "wrong motion"
    others = {j: round(sim.joint_value(j) - v, 5) for j, v in sim.initial_joints.items() if j != sim.part.joint}
    record.update(
        success=success,
        failure_stage=stage,
        joint_delta=round(moved, 5),
        joint_delta_unit="m" if sim.joint_kind == "slide" else "rad",
        threshold=round(need, 5),
        other_joint_deltas=others,
        grasps=[]
        if log is None
        else [{"waypoint": g.waypoint, "gap_m": round(g.gap_m, 4), "contact": g.in_contact} for g in log.grasps],
        touched=bool(log is not None and any(log.contact)),
        touched_part=touched_part,
        base="free-standing" if sim.free_base else f"mounted {MOUNTED.get(ep.object, 'on the support')}",
        base_shift_m=round(shift, 4),
        base_turn_deg=round(turn, 2),
        aborted=None if log is None else log.aborted,
        max_waypoint_error_m=None if log is None or not log.waypoint_errors_m else round(max(log.waypoint_errors_m), 4),
        sim_steps=0 if log is None else log.steps,
        trajectory=None
        if plan.trajectory is None
        else {
            "gripper": plan.trajectory.gripper.tolist(),
            "positions": np.round(plan.trajectory.positions, 4).tolist(),
            "orientations": np.round(plan.trajectory.orientations, 5).tolist(),
        },
        tcp_path=None if log is None else np.round(np.asarray(log.tcp)[::5], 4).tolist(),
        observe_s=round(t_obs - t0, 3),
        plan_s=round(t_plan - t_obs, 3),
        wall_s=round(time.perf_counter() - t0, 3),
    )
    return record


def default_builder() -> SceneBuilder:
    """A scene builder with the benchmark's camera (1280x720) and point budget."""
    return SceneBuilder(BuildConfig())
