"""The gripper of dme.sim.executor: it tracks waypoints in free space within tolerance and lifts a box it closes on."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dme.data.types import Trajectory
from dme.sim.executor import ExecutorConfig, add_gripper, execute

WORLD = """<mujoco><option timestep="0.002" integrator="implicitfast"/><worldbody>
<geom name="floor" type="plane" size="1 1 0.1"/>{extra}</worldbody></mujoco>"""
BOX = '<body name="box" pos="0.3 0 0.02"><freejoint/><geom type="box" size="0.02 0.02 0.02" mass="0.1"/></body>'


def _model(extra: str = "") -> tuple[mujoco.MjModel, mujoco.MjData]:
    root = add_gripper(ET.fromstring(WORLD.format(extra=extra)))
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    return model, mujoco.MjData(model)


def _down(yaw_deg: float = 0.0) -> np.ndarray:
    """Approach axis (x) pointing down, fingers closing along the world x axis rotated by ``yaw_deg``."""
    x = np.array([0.0, 0.0, -1.0])
    y = Rotation.from_euler("z", yaw_deg, degrees=True).apply([1.0, 0.0, 0.0])
    return Rotation.from_matrix(np.stack([x, y, np.cross(x, y)], axis=1)).as_quat()


def test_reaches_waypoints_in_free_space() -> None:
    model, data = _model()
    pos = np.array([[0.0, 0.0, 0.5], [0.2, 0.1, 0.6], [0.2, -0.1, 0.4], [-0.1, 0.0, 0.5]])
    quats = np.stack([_down(0), _down(45), _down(90), _down(-30)])
    log = execute(model, data, Trajectory(np.zeros(4, np.int8), pos, quats), ExecutorConfig(max_speed=0.2))
    assert log.aborted is None
    assert len(log.waypoint_errors_m) == 4
    assert max(log.waypoint_errors_m) < 0.005, log.waypoint_errors_m
    assert max(log.waypoint_errors_deg) < 2.0, log.waypoint_errors_deg
    # the speed limit holds: the target never moves faster than max_speed between samples
    t, target = np.asarray(log.times), np.asarray(log.target)
    speed = np.linalg.norm(np.diff(target, axis=0), axis=1) / np.diff(t)
    assert speed.max() <= 0.2 * 1.01


def test_closes_on_a_box_and_lifts_it() -> None:
    model, data = _model(BOX)
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "box")
    pos = np.array([[0.3, 0, 0.2], [0.3, 0, 0.02], [0.3, 0, 0.02], [0.3, 0, 0.2]])
    q = np.repeat(_down()[None], 4, axis=0)
    log = execute(model, data, Trajectory(np.array([0, 0, 1, 2], np.int8), pos, q))
    assert log.aborted is None
    assert len(log.grasps) == 1 and log.grasps[0].in_contact
    assert 0.03 < log.grasps[0].gap_m < 0.045  # the 4 cm box is between the pads
    assert data.xpos[box][2] > 0.15  # lifted with the gripper
    assert not log.lost_contact_while_closed


def test_misses_when_nothing_is_between_the_fingers() -> None:
    model, data = _model(BOX)
    pos = np.array([[0.0, 0.3, 0.2], [0.0, 0.3, 0.03], [0.0, 0.3, 0.03], [0.0, 0.3, 0.2]])
    q = np.repeat(_down()[None], 4, axis=0)
    log = execute(model, data, Trajectory(np.array([0, 0, 1, 2], np.int8), pos, q))
    assert len(log.grasps) == 1 and not log.grasps[0].in_contact and log.grasps[0].gap_m < 0.005


def test_refuses_a_model_without_the_gripper() -> None:
    model = mujoco.MjModel.from_xml_string(WORLD.format(extra=""))
    traj = Trajectory(np.zeros(1, np.int8), np.zeros((1, 3)), np.array([[0.0, 0, 0, 1]]))
    with pytest.raises(ValueError, match="add_gripper"):
        execute(model, mujoco.MjData(model), traj)
