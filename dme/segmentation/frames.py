"""Part frame of a segmented candidate (``T_scene_part``), defined so trajectories transfer between parts.

    from dme.segmentation.frames import part_frame
    T = part_frame(candidate_points, body_normal, sensor_origin)   # 4×4, part → scene

Definition (the synthetic generator's, ``dme/data/synthetic/shapes.py``, as far as a segmentation can see it):

* z = the unit normal of the body surface *behind* the candidate, pointing out of the body (towards the sensor,
  which sees the mounting face from outside);
* x = the mounting face's horizontal axis: ``up × z`` on faces that are not horizontal (front face → the user's
  right, right side → away from the user, left side → towards the user); on (near-)horizontal faces
  (|up × z| < sin 30°) the user's right projected onto the face. The user's right is ``user_right`` when given,
  else derived from the view: horizontal part of ``forward × up`` with forward = sensor → candidate;
* y = z × x (up on vertical faces);
* origin = the mounting point: the candidate's centroid projected along z onto the body surface (the plane
  through the lowest candidate points along z, i.e. where the part meets the body); ``body_offset`` gives that
  plane's height below the centroid when the caller measured it (the candidate generator does, from the ring of
  body points around the candidate).

``up`` is the scene's up axis, +z by default (the synthetic scenes and a robot's base frame are z-up; pass
``up=(0, -1, 0)`` for a raw camera frame with y pointing down).

Residual differences to the generator's frame: the generator knows the face's true normal and mount point; here
z is estimated from noisy body points around the part (a few degrees off), the origin is the centroid's projection
(not the true mount point: shifted for asymmetric parts such as a lever arm hanging to one side, and by occlusion),
and on horizontal faces the user's right comes from the sensor's azimuth (the generator's user stands at −y, the
sensor up to ±35° to the side), unless ``user_right`` is passed.

Run the tests: ``pytest tests/segmentation/test_frames.py``.
"""

from __future__ import annotations

import numpy as np

UP = np.array([0.0, 0.0, 1.0])
HORIZONTAL_SIN = 0.5  # |up × z| below sin 30°: the face counts as horizontal


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def frame_axes(
    normal: np.ndarray,
    view_dir: np.ndarray,
    up: np.ndarray = UP,
    user_right: np.ndarray | None = None,
) -> np.ndarray:
    """3×3 rotation with columns x, y, z (see the module docstring); ``view_dir`` = sensor → candidate."""
    z = _unit(np.asarray(normal, np.float64))
    up = _unit(np.asarray(up, np.float64))
    x = np.cross(up, z)
    if np.linalg.norm(x) < HORIZONTAL_SIN:
        if user_right is None:
            fwd = np.asarray(view_dir, np.float64)
            right = np.cross(fwd, up)
            if np.linalg.norm(right) < 1e-9:  # looking straight down: any horizontal axis
                right = np.cross(up, [1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.cross(up, [0.0, 1.0, 0.0])
        else:
            right = np.asarray(user_right, np.float64)
        x = right - np.dot(right, z) * z
        if np.linalg.norm(x) < 1e-9:
            x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x = _unit(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def part_frame(
    points: np.ndarray,
    body_normal: np.ndarray,
    sensor_origin: np.ndarray | None = None,
    body_offset: float | None = None,
    up: np.ndarray = UP,
    user_right: np.ndarray | None = None,
) -> np.ndarray:
    """``T_scene_part`` (4×4) of a candidate with scene-frame ``points`` on a body with normal ``body_normal``.

    ``body_normal`` is flipped to face ``sensor_origin`` when one is given. ``body_offset`` (m): height of the body
    surface below the centroid along the normal; when None, the 5th-percentile height of the points is used.
    """
    pts = np.asarray(points, np.float64)
    c = pts.mean(axis=0)
    n = _unit(np.asarray(body_normal, np.float64))
    origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
    if sensor_origin is not None and np.dot(n, origin - c) < 0:
        n = -n
    R = frame_axes(n, c - origin, up, user_right)
    if body_offset is None:
        h = (pts - c) @ n
        body_offset = float(-np.percentile(h, 5)) if h.size else 0.0
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = c - body_offset * n
    return T


def to_part_frame(points: np.ndarray, T_scene_part: np.ndarray) -> np.ndarray:
    """Scene-frame points → part-frame points (``T⁻¹ p``)."""
    R, t = T_scene_part[:3, :3], T_scene_part[:3, 3]
    return ((np.asarray(points, np.float64) - t) @ R).astype(np.float32)
