"""Trajectory processing of the Robobarista tool (docs/method.md §2): gripper-change insertion, interpolation,
15-waypoint normalisation, the 150-d encoding and rigid transforms part frame ↔ scene frame.

The semantics follow the dataset's own tool (``trajectory.py``/``wp_interpolation.py``) as described in the
data pack README ("DTW-MT reference statistics"):

1. :func:`insert_gripper_changes` — at a gripper change between waypoints k−1 and k a copy of waypoint k−1
   with the new state is inserted, so the change happens in place.
2. :func:`interpolate` — between consecutive entries with equal state, ``n = ceil(max(d/1 cm, θ/5°))`` steps,
   end-exclusive (positions linear by repeated addition of the step, quaternions SLERP); an entry followed by
   a state change is kept as it is; the last entry is appended.
3. :func:`normalize_length` — the tool's ``get_length_normalized`` (front padding or 15 backward chunks).
4. :func:`encode` — ``[one-hot(open, closed, holding), x, y, z, qx, qy, qz, qw]`` per waypoint, 15 × 10.

Run the tests: ``pytest tests/test_trajectory.py``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from dme.data.types import DataError, Trajectory

STEP_M = 0.01  # interpolation step, metres
STEP_DEG = 5.0  # interpolation step, degrees
N_WAYPOINTS = 15  # normalised length
WAYPOINT_DIM = 10  # 3 one-hot + 3 position + 4 quaternion
ENCODING_DIM = N_WAYPOINTS * WAYPOINT_DIM  # 150
_SLERP_EPS = float(np.finfo(float).eps) * 100  # the tool's quatEps


# --------------------------------------------------------------------------------------------------------------
# quaternion and frame helpers (xyzw, vectorised through scipy)


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product ``q1 ⊗ q2`` of xyzw quaternions (broadcast over leading axes): rotate by q2, then q1."""
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    x1, y1, z1, w1 = np.moveaxis(q1, -1, 0)
    x2, y2, z2, w2 = np.moveaxis(q2, -1, 0)
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """xyzw quaternion(s) (..., 4) → rotation matrices (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) → unit xyzw quaternions (..., 4) (scipy's sign convention, w ≥ 0)."""
    R = np.asarray(R, dtype=np.float64)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(*R.shape[:-2], 4)


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4×4 transform (``R^T``, ``−R^T t``)."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def transform(traj: Trajectory, T: np.ndarray) -> Trajectory:
    """Map every waypoint pose by the rigid transform ``T`` (4×4), e.g. ``Part.frame`` (part → scene frame).

    Positions become ``R p + t``, orientations ``q_T ⊗ q``. Use ``transform(traj, invert_transform(T))`` (or
    :func:`transform_inverse`) for scene → part frame.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise DataError(f"transform: shape {T.shape} is not 4×4")
    R, t = T[:3, :3], T[:3, 3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise DataError("transform: rotation block is not a proper rotation matrix")
    q_T = matrix_to_quat(R)
    positions = traj.positions @ R.T + t
    orientations = quat_multiply(q_T[None, :], traj.orientations)
    return Trajectory(traj.gripper.copy(), positions, orientations)


def transform_inverse(traj: Trajectory, T: np.ndarray) -> Trajectory:
    """The inverse of :func:`transform`: map poses by ``T⁻¹`` (e.g. scene frame → part frame)."""
    return transform(traj, invert_transform(T))


# --------------------------------------------------------------------------------------------------------------
# §2: insertion, interpolation, normalisation


def insert_gripper_changes(traj: Trajectory) -> Trajectory:
    """At every gripper change between waypoints k−1 and k, insert a copy of waypoint k−1 with the new state."""
    g = traj.gripper
    changes = np.nonzero(g[1:] != g[:-1])[0] + 1  # k with g[k] != g[k-1]
    if changes.size == 0:
        return traj
    # source index of every output entry; the inserted copy of k−1 takes the state of k
    src = np.insert(np.arange(len(traj)), changes, changes - 1)
    grip = np.insert(g, changes, g[changes])
    return Trajectory(grip, traj.positions[src], traj.orientations[src])


def _n_steps(p_a: np.ndarray, p_b: np.ndarray, q_a: np.ndarray, q_b: np.ndarray, step_m: float, step_rad: float) -> int:
    dot = float(np.dot(q_a, q_b))
    cos = min(1.0, max(-1.0, 2.0 * dot * dot - 1.0))
    theta = math.acos(cos)
    d = math.sqrt(float(np.sum((p_b - p_a) ** 2)))
    return math.ceil(max(d / step_m, theta / step_rad))


def _slerp(qi: np.ndarray, qn: np.ndarray, t: float) -> np.ndarray:
    """The tool's SLERP: shortest arc, returns ``qn`` when the quaternions (nearly) coincide."""
    if np.linalg.norm(qi + qn) < np.linalg.norm(qi - qn):
        qn = -qn
    if t == 0:
        return qi
    if t == 1:
        return qn
    c = float(np.dot(qi, qn))
    if (1 - c) <= _SLERP_EPS or (1 + c) <= _SLERP_EPS:
        return qn
    theta = math.acos(c)
    s = math.sin(theta)
    return qi * (math.sin((1 - t) * theta) / s) + qn * (math.sin(t * theta) / s)


def _segment(p_a: np.ndarray, p_b: np.ndarray, q_a: np.ndarray, q_b: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
    """n end-exclusive steps from a towards b (n ≤ 1: just a). Positions by repeated addition, like the tool."""
    if n <= 1:
        return p_a[None].copy(), q_a[None].copy()
    step = (p_b - p_a) / float(n)
    pos = np.empty((n, 3))
    pos[0] = p_a
    nxt = p_a + step
    for i in range(1, n):
        pos[i] = nxt
        nxt = nxt + step
    quats = np.empty((n, 4))
    quats[0] = q_a
    dt = 1 / float(n)
    t = dt
    for i in range(1, n):
        quats[i] = _slerp(q_a, q_b, t)
        t += dt
    return pos, quats


def interpolate(traj: Trajectory, step_m: float = STEP_M, step_deg: float = STEP_DEG) -> Trajectory:
    """Insert the gripper changes, then interpolate between consecutive entries with the same state.

    ``n = ceil(max(d/step_m, θ/step_deg))`` end-exclusive steps with θ = arccos(2⟨q_a,q_b⟩²−1); an entry whose
    successor has another state is kept as it is; the last entry is appended. The result is what DTW-MT
    compares (the tool's ``trajectory_array``). Not idempotent: pass the raw trajectory.
    """
    full = insert_gripper_changes(traj)
    g, P, Q = full.gripper, full.positions, full.orientations
    step_rad = math.radians(step_deg)
    grips: list[np.ndarray] = []
    poss: list[np.ndarray] = []
    quats: list[np.ndarray] = []
    for i in range(len(full) - 1):
        if g[i] != g[i + 1]:
            grips.append(g[i : i + 1])
            poss.append(P[i : i + 1])
            quats.append(Q[i : i + 1])
            continue
        n = _n_steps(P[i], P[i + 1], Q[i], Q[i + 1], step_m, step_rad)
        p, q = _segment(P[i], P[i + 1], Q[i], Q[i + 1], n)
        grips.append(np.full(len(p), g[i], np.int8))
        poss.append(p)
        quats.append(q)
    grips.append(g[-1:])
    poss.append(P[-1:])
    quats.append(Q[-1:])
    return Trajectory(np.concatenate(grips), np.concatenate(poss), np.concatenate(quats))


def normalized_indices(gripper: np.ndarray, n: int = N_WAYPOINTS) -> np.ndarray:
    """Indices into an (interpolated) sequence chosen by the tool's ``get_length_normalized``.

    * L ≤ n: front-pad with copies of the first point (index 0 repeated n−L+1 times, then 1..L−1).
    * L > n: k = L // n; walk backwards from the end in n chunks of k points. Within a chunk (visited from its
      latest point backwards) a *gripper change point* is a point whose state differs from the state of the
      point visited just before it (i.e. the last point of the earlier state, in forward time); if several
      occur the earliest in time is kept, as in the tool's loop. Otherwise the chunk's middle point is kept:
      the point ``k // 2`` steps back from the chunk's latest point (the tool's ``j == k / 2`` in Python 2).
      Changes across a chunk boundary are not seen (the tool restarts at each chunk). The earliest L mod n
      points are never visited.
    """
    size = len(gripper)
    if size <= n:
        return np.concatenate([np.zeros(n - size, np.int64), np.arange(size, dtype=np.int64)])
    k = size // n
    out = np.empty(n, np.int64)
    p = size - 1
    for c in range(n):
        chunk = np.arange(p, p - k, -1)  # latest → earliest
        g = gripper[chunk]
        changed = np.nonzero(g[1:] != g[:-1])[0]
        out[n - 1 - c] = chunk[changed[-1] + 1] if changed.size else chunk[k // 2]
        p -= k
    return out


def normalize_length(traj: Trajectory, n: int = N_WAYPOINTS) -> Trajectory:
    """The tool's ``get_length_normalized`` (see :func:`normalized_indices`); pass an interpolated trajectory."""
    idx = normalized_indices(traj.gripper, n)
    return Trajectory(traj.gripper[idx], traj.positions[idx], traj.orientations[idx])


# --------------------------------------------------------------------------------------------------------------
# 150-d encoding


def _encode_normalized(norm: Trajectory) -> np.ndarray:
    out = np.zeros((len(norm), WAYPOINT_DIM), np.float64)
    out[np.arange(len(norm)), norm.gripper.astype(np.int64)] = 1.0
    out[:, 3:6] = norm.positions
    out[:, 6:10] = norm.orientations
    return out.reshape(-1).astype(np.float32)


def encode(traj: Trajectory, interpolated: bool = False) -> np.ndarray:
    """Raw trajectory → (150,) float32: interpolate, normalise to 15 waypoints, then per waypoint
    ``[one-hot(open, closed, holding), x, y, z, qx, qy, qz, qw]``, row-major by waypoint."""
    inter = traj if interpolated else interpolate(traj)
    return _encode_normalized(normalize_length(inter, N_WAYPOINTS))


def encode_batch(trajs: Sequence[Trajectory], interpolated: bool = False) -> np.ndarray:
    """(B, 150) float32 of :func:`encode` for each trajectory."""
    if len(trajs) == 0:
        return np.zeros((0, ENCODING_DIM), np.float32)
    return np.stack([encode(t, interpolated) for t in trajs])


def decode(vec: np.ndarray) -> Trajectory:
    """(150,) (or (15, 10)) encoding → 15-waypoint trajectory: argmax of the one-hot, renormalised quaternion."""
    v = np.asarray(vec, dtype=np.float64)
    if v.size % WAYPOINT_DIM or v.ndim not in (1, 2):
        raise DataError(f"decode: shape {v.shape} is not (k·{WAYPOINT_DIM},) or (k, {WAYPOINT_DIM})")
    v = v.reshape(-1, WAYPOINT_DIM)
    q = v[:, 6:10]
    norms = np.linalg.norm(q, axis=1)
    if np.any(norms < 1e-8) or not np.all(np.isfinite(v)):
        raise DataError("decode: zero or non-finite quaternion in the encoding")
    return Trajectory(np.argmax(v[:, :3], axis=1).astype(np.int8), v[:, 3:6], q / norms[:, None])
