"""Primitive solids (boxes, cylinders), rotations and an analytic ray caster for the synthetic scenes.

World (scene) frame: x to the user's right, y away from the user (into the scene), z up; the table top is z = 0.
A primitive is given in its own local frame (box centred at the origin with half extents ``size``; cylinder
along local z, centred, ``size = (radius, half_height, 0)``) and placed by ``pose`` (4×4, local → world).

    python -c "from dme.data.synthetic.geometry import raycast; help(raycast)"
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOX = 0
CYLINDER = 1


@dataclass(frozen=True)
class Primitive:
    kind: int  # BOX or CYLINDER
    pose: np.ndarray  # 4×4 local → world
    size: tuple[float, float, float]  # box: half extents; cylinder: (radius, half height, 0)
    label: int  # part index, -1 body, -2 background


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` (rad, right-handed) about the unit vector ``axis``."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def frame_with_z(z: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """Rotation whose third column is ``z`` and whose first column is ``x_hint`` made orthogonal to it."""
    z = np.asarray(z, float) / np.linalg.norm(z)
    x = np.asarray(x_hint, float) - np.dot(x_hint, z) * z
    if np.linalg.norm(x) < 1e-8:
        x = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
        x = x - np.dot(x, z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def box(center: np.ndarray, half: tuple[float, float, float], label: int, R: np.ndarray | None = None) -> Primitive:
    return Primitive(BOX, pose(np.eye(3) if R is None else R, np.asarray(center, float)), tuple(half), label)


def cylinder(base: np.ndarray, axis: np.ndarray, radius: float, length: float, label: int) -> Primitive:
    """Cylinder from ``base`` along ``axis`` (unit) for ``length``."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    R = frame_with_z(axis, np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0]))
    return Primitive(CYLINDER, pose(R, np.asarray(base, float) + axis * length / 2), (radius, length / 2, 0.0), label)


def transform_primitive(p: Primitive, T: np.ndarray) -> Primitive:
    return Primitive(p.kind, T @ p.pose, p.size, p.label)


def corners(p: Primitive) -> np.ndarray:
    """8 corners of the primitive's bounding box in the world frame."""
    h = np.array(p.size) if p.kind == BOX else np.array([p.size[0], p.size[0], p.size[1]])
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float) * h
    return s @ p.pose[:3, :3].T + p.pose[:3, 3]


def raycast(origin: np.ndarray, dirs: np.ndarray, prims: list[Primitive]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of each ray ``origin + t·dirs[i]`` (origin outside every solid).

    Returns ``t`` (inf where nothing is hit), the label of the hit primitive and the world normal at the hit.
    """
    n = dirs.shape[0]
    best_t = np.full(n, np.inf)
    best_label = np.full(n, -3, np.int32)
    best_normal = np.zeros((n, 3))
    for p in prims:
        R, c = p.pose[:3, :3], p.pose[:3, 3]
        # bounding-sphere pre-test: only rays passing within the sphere are intersected exactly
        radius = float(np.linalg.norm(p.size)) if p.kind == BOX else float(np.hypot(p.size[0], p.size[1]))
        v = c - origin
        proj = dirs @ v
        cand = np.nonzero((float(v @ v) - proj * proj <= radius * radius) & (proj > -radius))[0]
        if cand.size == 0:
            continue
        o = R.T @ (origin - c)
        d = dirs[cand] @ R  # = (R.T @ dirs.T).T
        if p.kind == BOX:
            t, nl = _ray_box(o, d, np.array(p.size))
        else:
            t, nl = _ray_cylinder(o, d, p.size[0], p.size[1])
        closer = t < best_t[cand]
        if np.any(closer):
            idx = cand[closer]
            best_t[idx] = t[closer]
            best_label[idx] = p.label
            best_normal[idx] = nl[closer] @ R.T
    return best_t, best_label, best_normal


def _ray_box(o: np.ndarray, d: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1 = (-h - o) * inv
        t2 = (h - o) * inv
    tnear = np.minimum(t1, t2)
    tfar = np.maximum(t1, t2)
    axis = np.argmax(tnear, axis=1)
    t_in = tnear[np.arange(len(d)), axis]
    t_out = tfar.min(axis=1)
    hit = (t_in <= t_out) & (t_in > 1e-9)
    t = np.where(hit, t_in, np.inf)
    nl = np.zeros_like(d)
    nl[np.arange(len(d)), axis] = -np.sign(d[np.arange(len(d)), axis])
    return t, nl


def _ray_cylinder(o: np.ndarray, d: np.ndarray, r: float, hh: float) -> tuple[np.ndarray, np.ndarray]:
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
    c = o[0] ** 2 + o[1] ** 2 - r * r
    disc = b * b - 4 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * np.maximum(a, 1e-15))
    zs = o[2] + ts * d[:, 2]
    side = (disc > 0) & (a > 1e-15) & (ts > 1e-9) & (np.abs(zs) <= hh)
    t = np.where(side, ts, np.inf)
    nl = np.zeros_like(d)
    ps = o + ts[:, None] * d
    nl[:, 0] = ps[:, 0] / r
    nl[:, 1] = ps[:, 1] / r
    with np.errstate(divide="ignore", invalid="ignore"):
        for zc in (hh, -hh):
            tc = (zc - o[2]) / np.where(np.abs(d[:, 2]) < 1e-12, 1e-12, d[:, 2])
            pc = o + tc[:, None] * d
            cap = (tc > 1e-9) & (pc[:, 0] ** 2 + pc[:, 1] ** 2 <= r * r) & (tc < t)
            t = np.where(cap, tc, t)
            nl[cap] = [0.0, 0.0, np.sign(zc)]
    return t, nl
