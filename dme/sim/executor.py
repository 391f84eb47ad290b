"""A floating parallel-jaw gripper in MuJoCo that follows a scene-frame :class:`~dme.data.types.Trajectory`.

The gripper (MJCF of its own, :func:`gripper_elements`): a body on a free joint, gravity-compensated, held to a
mocap body by a soft weld, with two slide fingers driven by position actuators whose forces are limited
(``forcerange``). Its frame is the tool frame of the waypoints: the origin (the TCP) lies midway between the two
finger pads, x is the approach axis (wrist → fingertips, as :mod:`dme.motion` reads it), the fingers close along
y. :func:`execute` moves the mocap target from waypoint to waypoint at no more than ``max_speed`` (m/s) and
``max_angular_speed`` (rad/s), positions linear and orientations SLERP, and changes the fingers where the gripper
state changes (``open`` opens, ``closed`` / ``holding`` close with the force limit), in place before the move to
the waypoint that carries the new state (the convention of :func:`dme.trajectory.insert_gripper_changes`).

Any client can reuse it on its own MJCF::

    import xml.etree.ElementTree as ET
    root = ET.fromstring(my_mjcf)                       # anything with a <worldbody>
    add_gripper(root)                                   # the gripper's bodies, weld, actuators, exclusions
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    data = mujoco.MjData(model)
    log = execute(model, data, trajectory, ExecutorConfig(max_speed=0.1))
    log.waypoint_errors_m, log.grasps                   # how well it tracked, what the fingers closed on

Run the tests: ``pytest tests/sim/test_executor.py``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from dme.data.types import Gripper, Trajectory

PREFIX = "dme_gripper"
BODY = PREFIX
TARGET = f"{PREFIX}_target"
FINGERS = (f"{PREFIX}_finger_l", f"{PREFIX}_finger_r")
PADS = (f"{PREFIX}_pad_l", f"{PREFIX}_pad_r")
PALM = f"{PREFIX}_palm"
MAX_HALF_OPENING = 0.045  # m: each finger's travel; the jaws open to 9 cm
PAD_HALF = (0.012, 0.006, 0.012)  # m: pad half sizes along the approach axis, the closing axis and the third


@dataclass(frozen=True)
class ExecutorConfig:
    """Limits of the gripper and of its motion; lengths in metres, times in seconds."""

    max_speed: float = 0.15  # the target's linear speed limit between waypoints
    max_angular_speed: float = 1.5  # rad/s
    finger_force: float = 20.0  # N: each finger actuator's force range
    finger_kp: float = 1000.0  # N/m: position gain of the finger actuators
    open_half_width: float = 0.035  # the finger target when open (7 cm jaws; the travel allows 9 cm)
    grip_settle_s: float = 0.4  # in place after a gripper change
    waypoint_settle_s: float = 0.05  # in place at each waypoint
    start_settle_s: float = 0.1
    record_every: int = 10  # physics steps per logged sample
    weld_solref: tuple[float, float] = (0.01, 1.0)  # the mocap weld's time constant and damping ratio
    max_tracking_error: float = 0.10  # m: abort when the gripper lags its target by more (blocked, jammed)

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_angular_speed", "finger_force", "finger_kp", "open_half_width"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ExecutorConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.open_half_width > MAX_HALF_OPENING:
            raise ValueError(f"ExecutorConfig.open_half_width {self.open_half_width} > {MAX_HALF_OPENING}")


@dataclass(frozen=True)
class GraspEvent:
    """The fingers after closing at ``waypoint``: their gap (m) and whether a pad touches anything not the gripper."""

    waypoint: int
    gap_m: float
    in_contact: bool


@dataclass
class ExecutionLog:
    """What happened: tracking at each waypoint, the grasps, and samples of the run (every ``record_every`` steps)."""

    waypoint_errors_m: list[float] = field(default_factory=list)
    waypoint_errors_deg: list[float] = field(default_factory=list)
    grasps: list[GraspEvent] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    tcp: list[list[float]] = field(default_factory=list)  # gripper position per sample
    target: list[list[float]] = field(default_factory=list)  # mocap position per sample
    gap: list[float] = field(default_factory=list)  # finger gap per sample
    closed: list[bool] = field(default_factory=list)  # commanded closed per sample
    contact: list[bool] = field(default_factory=list)  # a pad touches something per sample
    touched_bodies: set[int] = field(default_factory=set)  # every body a pad touched (sampled)
    steps: int = 0
    aborted: str | None = None  # why the run stopped early, None when it ran to the end

    @property
    def lost_contact_while_closed(self) -> bool:
        """A grasp that held something and later, still closed, touched nothing: a slip."""
        held = False
        for c, k in zip(self.contact, self.closed, strict=True):
            if not k:
                held = False
            elif c:
                held = True
            elif held:
                return True
        return False


def gripper_elements(config: ExecutorConfig | None = None) -> dict[str, list[ET.Element]]:
    """The gripper's MJCF pieces by the section they go in: ``worldbody`` (mocap target and gripper bodies),
    ``equality`` (the weld), ``actuator`` (the two finger drives), ``contact`` (finger-finger exclusion)."""
    cfg = config or ExecutorConfig()
    px, py, pz = PAD_HALF
    pad = {"type": "box", "size": f"{px} {py} {pz}", "friction": "1.5 0.02 0.002", "condim": "4"}
    pad.update({"solref": "0.005 1", "solimp": "0.95 0.99 0.001", "rgba": "0.2 0.2 0.2 1", "group": "2"})
    pad["mass"] = "0.05"
    pad["priority"] = "1"  # contacts take the pads' stiff solref / solimp, not the softer ones of the object
    target = ET.Element("body", name=TARGET, mocap="true", pos="0 0 2")
    gripper = ET.Element("body", name=BODY, pos="0 0 2", gravcomp="1")
    ET.SubElement(gripper, "freejoint", name=f"{PREFIX}_free")
    ET.SubElement(gripper, "geom", name=PALM, type="box", pos=f"{-px - 0.012} 0 0", size=f"0.01 0.02 {pz}")
    gripper[-1].attrib.update({"mass": "0.4", "rgba": "0.3 0.3 0.35 1", "group": "2"})
    for sign, finger, pad_name in ((1, FINGERS[0], PADS[0]), (-1, FINGERS[1], PADS[1])):
        body = ET.SubElement(gripper, "body", name=finger, gravcomp="1")
        ET.SubElement(
            body,
            "joint",
            name=finger,
            type="slide",
            axis=f"0 {sign} 0",
            range=f"0 {MAX_HALF_OPENING}",
            damping="5",
            armature="0.01",
        )
        ET.SubElement(body, "geom", name=pad_name, pos=f"0 {sign * py} 0", **pad)
    weld = ET.Element("weld", body1=BODY, body2=TARGET, relpose="0 0 0 1 0 0 0")
    weld.set("solref", f"{cfg.weld_solref[0]} {cfg.weld_solref[1]}")
    acts = [
        ET.Element(
            "position",
            name=f,
            joint=f,
            kp=str(cfg.finger_kp),
            ctrlrange=f"-0.01 {MAX_HALF_OPENING}",
            forcerange=f"{-cfg.finger_force} {cfg.finger_force}",
            forcelimited="true",
        )
        for f in FINGERS
    ]
    excl = ET.Element("exclude", body1=FINGERS[0], body2=FINGERS[1])
    return {"worldbody": [target, gripper], "equality": [weld], "actuator": acts, "contact": [excl]}


def add_gripper(root: ET.Element, config: ExecutorConfig | None = None) -> ET.Element:
    """Add the gripper to an MJCF tree (``<mujoco>``) in place; returns ``root``."""
    if root.tag != "mujoco" or root.find("worldbody") is None:
        raise ValueError("add_gripper: expected a <mujoco> element with a <worldbody>")
    for section, elements in gripper_elements(config).items():
        parent = root.find(section)
        if parent is None:
            parent = ET.SubElement(root, section)
        parent.extend(elements)
    return root


def _wxyz(q_xyzw: np.ndarray) -> np.ndarray:
    return np.asarray([q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]], np.float64)


class _Ids:
    def __init__(self, model: mujoco.MjModel) -> None:
        def get(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, name)
            if i < 0:
                raise ValueError(f"execute: the model has no {name!r}; add the gripper with add_gripper()")
            return i

        self.body = get(mujoco.mjtObj.mjOBJ_BODY, BODY)
        self.mocap = int(model.body_mocapid[get(mujoco.mjtObj.mjOBJ_BODY, TARGET)])
        free = get(mujoco.mjtObj.mjOBJ_JOINT, f"{PREFIX}_free")
        self.qpos, self.qvel = int(model.jnt_qposadr[free]), int(model.jnt_dofadr[free])
        self.fingers_q = [int(model.jnt_qposadr[get(mujoco.mjtObj.mjOBJ_JOINT, f)]) for f in FINGERS]
        self.acts = [get(mujoco.mjtObj.mjOBJ_ACTUATOR, f) for f in FINGERS]
        self.gripper_bodies = {self.body} | {get(mujoco.mjtObj.mjOBJ_BODY, f) for f in FINGERS}
        self.pads = {get(mujoco.mjtObj.mjOBJ_GEOM, p) for p in PADS}


def _pad_contacts(model: mujoco.MjModel, data: mujoco.MjData, ids: _Ids) -> set[int]:
    """The bodies (not the gripper's) that a finger pad touches now."""
    out: set[int] = set()
    for c in data.contact[: data.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        for a, b in ((g1, g2), (g2, g1)):
            if a in ids.pads and int(model.geom_bodyid[b]) not in ids.gripper_bodies:
                out.add(int(model.geom_bodyid[b]))
    return out


def place_gripper(
    model: mujoco.MjModel, data: mujoco.MjData, position: np.ndarray, quat_xyzw: np.ndarray, half_width: float
) -> None:
    """Teleport the gripper and its target to a pose, fingers at ``half_width``, at rest (then ``mj_forward``)."""
    ids = _Ids(model)
    q = _wxyz(np.asarray(quat_xyzw, np.float64))
    data.qpos[ids.qpos : ids.qpos + 3] = position
    data.qpos[ids.qpos + 3 : ids.qpos + 7] = q
    data.qvel[ids.qvel : ids.qvel + 6] = 0.0
    data.mocap_pos[ids.mocap] = position
    data.mocap_quat[ids.mocap] = q
    for qa, act in zip(ids.fingers_q, ids.acts, strict=True):
        data.qpos[qa] = half_width
        data.ctrl[act] = half_width
    mujoco.mj_forward(model, data)


def tcp_pose(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """The gripper's position and orientation (xyzw) now."""
    b = _Ids(model).body
    w = data.xquat[b]
    return data.xpos[b].copy(), np.array([w[1], w[2], w[3], w[0]])


def execute(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    trajectory: Trajectory,
    config: ExecutorConfig | None = None,
    on_sample: Callable[[mujoco.MjData], None] | None = None,
) -> ExecutionLog:
    """Run ``trajectory`` (scene frame = the model's world frame) from its first waypoint, where the gripper is put.

    ``on_sample`` is called with the data at every logged sample (to render frames). The run stops early
    (``aborted``) when the gripper lags its target by more than ``config.max_tracking_error`` or the simulation
    becomes unstable."""
    cfg = config or ExecutorConfig()
    ids = _Ids(model)
    dt = float(model.opt.timestep)
    P, Q, G = trajectory.positions, trajectory.orientations, trajectory.gripper
    log = ExecutionLog()
    closed = G[0] != Gripper.OPEN
    place_gripper(model, data, P[0], Q[0], 0.0 if closed else cfg.open_half_width)

    def set_fingers(is_closed: bool) -> None:
        for act in ids.acts:
            data.ctrl[act] = -0.01 if is_closed else cfg.open_half_width

    def step(n: int, target_p: np.ndarray | None = None, target_q: np.ndarray | None = None) -> bool:
        for _ in range(n):
            if target_p is not None:
                data.mocap_pos[ids.mocap] = target_p
            if target_q is not None:
                data.mocap_quat[ids.mocap] = target_q
            mujoco.mj_step(model, data)
            log.steps += 1
            if log.steps % cfg.record_every == 0:
                log.times.append(float(data.time))
                log.tcp.append([float(x) for x in data.xpos[ids.body]])
                log.target.append([float(x) for x in data.mocap_pos[ids.mocap]])
                log.gap.append(float(sum(data.qpos[q] for q in ids.fingers_q)))
                log.closed.append(bool(closed))
                touching = _pad_contacts(model, data, ids)
                log.contact.append(bool(touching))
                log.touched_bodies |= touching
                if on_sample is not None:
                    on_sample(data)
            if not np.all(np.isfinite(data.qpos)):
                log.aborted = "simulation unstable"
                return False
            if np.linalg.norm(data.xpos[ids.body] - data.mocap_pos[ids.mocap]) > cfg.max_tracking_error:
                log.aborted = "tracking error: the gripper is blocked"
                return False
        return True

    def settle_and_measure(k: int) -> bool:
        ok = step(max(1, round(cfg.waypoint_settle_s / dt)))
        p, q = tcp_pose(model, data)
        log.waypoint_errors_m.append(float(np.linalg.norm(p - P[k])))
        rel = Rotation.from_quat(q) * Rotation.from_quat(Q[k]).inv()
        log.waypoint_errors_deg.append(float(np.degrees(rel.magnitude())))
        return ok

    set_fingers(closed)
    if not step(max(1, round(cfg.start_settle_s / dt))) or not settle_and_measure(0):
        return log
    for k in range(1, len(P)):
        now_closed = G[k] != Gripper.OPEN
        if now_closed != closed:
            closed = now_closed
            set_fingers(closed)
            if not step(max(1, round(cfg.grip_settle_s / dt))):
                return log
            if closed:
                gap = float(sum(data.qpos[q] for q in ids.fingers_q))
                log.grasps.append(GraspEvent(k - 1, gap, bool(_pad_contacts(model, data, ids))))
        dist = float(np.linalg.norm(P[k] - P[k - 1]))
        r0, r1 = Rotation.from_quat(Q[k - 1]), Rotation.from_quat(Q[k])
        ang = float((r1 * r0.inv()).magnitude())
        duration = max(dist / cfg.max_speed, ang / cfg.max_angular_speed, dt)
        n = max(1, int(np.ceil(duration / dt)))
        slerp = Slerp([0.0, 1.0], Rotation.concatenate([r0, r1]))
        quats = slerp(np.linspace(0.0, 1.0, n + 1)[1:]).as_quat()
        for i in range(n):
            s = (i + 1) / n
            if not step(1, P[k - 1] + s * (P[k] - P[k - 1]), _wxyz(quats[i])):
                return log
        if not settle_and_measure(k):
            return log
    return log
