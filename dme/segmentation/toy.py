"""Small labelled scenes for segmentation tests and benchmarks (independent of the synthetic dataset generator).

    from dme.segmentation.toy import toy_scene
    scene = toy_scene("panel_knob", n_points=20_000)        # a plane with one knob
    scene = toy_scene("box_lever_handle", n_points=100_000)  # wall, table, a box with a lever and a handle

Built in camera coordinates (sensor at the origin looking along +z, x right, y down) and returned in the synthetic
scenes' convention (x right, y away from the user, z up; the sensor still at the origin): (x, y, z) → (x, z, −y).
Only surfaces facing the sensor are sampled (no occlusion test), with 1 mm Gaussian noise.
Labels follow :class:`dme.data.types.Scene`: part index, -1 body, -2 background.
"""

from __future__ import annotations

import numpy as np

from dme.data.types import Scene

TOY_SCENES = ("panel_knob", "box_lever_handle")


def _rect(rng: np.random.Generator, n: int, center: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """n points uniformly on the rectangle center + a·u + b·v, a, b ∈ [−1, 1]."""
    ab = rng.uniform(-1, 1, (n, 2))
    return center + ab[:, :1] * u + ab[:, 1:] * v


def _box_front(rng: np.random.Generator, density: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Points on the faces of an axis-aligned box [lo, hi] that face a sensor at the origin (z towards −z)."""
    c = (lo + hi) / 2
    h = (hi - lo) / 2
    faces = [
        (np.array([c[0], c[1], lo[2]]), np.array([h[0], 0, 0]), np.array([0, h[1], 0]), 4 * h[0] * h[1]),  # front
    ]
    # side faces visible when the box is off-axis
    faces.append(
        (
            np.array([lo[0] if c[0] > 0 else hi[0], c[1], c[2]]),
            np.array([0, h[1], 0]),
            np.array([0, 0, h[2]]),
            4 * h[1] * h[2],
        )
    )
    faces.append(
        (
            np.array([c[0], lo[1] if c[1] > 0 else hi[1], c[2]]),
            np.array([h[0], 0, 0]),
            np.array([0, 0, h[2]]),
            4 * h[0] * h[2],
        )
    )
    out = [_rect(rng, max(1, int(area * density)), fc, u, v) for fc, u, v, area in faces]
    return np.concatenate(out)


def _cylinder_z(
    rng: np.random.Generator, density: float, center: np.ndarray, radius: float, length: float
) -> np.ndarray:
    """A cylinder along −z from ``center`` (on the body surface) towards the sensor: side + cap (facing the sensor)."""
    side_n = max(1, int(2 * np.pi * radius * length * density / 2))  # the half facing the sensor
    th = rng.uniform(0, 2 * np.pi, side_n)
    t = rng.uniform(0, length, side_n)
    side = np.stack([center[0] + radius * np.cos(th), center[1] + radius * np.sin(th), center[2] - t], axis=1)
    cap_n = max(1, int(np.pi * radius**2 * density))
    r = radius * np.sqrt(rng.uniform(0, 1, cap_n))
    th = rng.uniform(0, 2 * np.pi, cap_n)
    cap = np.stack([center[0] + r * np.cos(th), center[1] + r * np.sin(th), np.full(cap_n, center[2] - length)], axis=1)
    return np.concatenate([side, cap])


def toy_scene(name: str = "box_lever_handle", n_points: int = 50_000, seed: int = 0, noise: float = 0.001) -> Scene:
    """A labelled scene with about ``n_points`` points (see the module docstring)."""
    rng = np.random.default_rng(seed)
    chunks: list[tuple[np.ndarray, int]] = []
    if name == "panel_knob":
        panel = (np.array([0.0, 0.0, 0.8]), np.array([0.2, 0, 0]), np.array([0, 0.15, 0]))
        area = {"panel": 0.4 * 0.3, "knob": 2 * np.pi * 0.018 * 0.025 / 2 + np.pi * 0.018**2}
        density = n_points / sum(area.values())
        chunks.append((_rect(rng, int(area["panel"] * density), *panel), -1))
        chunks.append((_cylinder_z(rng, density, np.array([0.05, 0.02, 0.8]), 0.018, 0.025), 0))
        part_names: tuple[str, ...] = ("knob",)
    elif name == "box_lever_handle":
        lo, hi = np.array([-0.2, -0.15, 0.9]), np.array([0.2, 0.15, 1.15])
        lever_lo, lever_hi = np.array([-0.15, -0.05, 0.87]), np.array([-0.13, 0.03, 0.9])  # 2 × 8 cm, 3 cm off
        hbar_lo, hbar_hi = np.array([0.05, 0.08, 0.86]), np.array([0.17, 0.095, 0.875])  # handle bar 12 cm
        posts = [
            (np.array([0.05, 0.08, 0.875]), np.array([0.065, 0.095, 0.9])),
            (np.array([0.155, 0.08, 0.875]), np.array([0.17, 0.095, 0.9])),
        ]
        wall_area, table_area, box_area = 1.6 * 1.0, 1.6 * 0.6, 0.4 * 0.3 + 0.3 * 0.25 + 0.4 * 0.25
        part_area = 0.02 * 0.08 + 0.08 * 0.03 * 2 + 0.12 * 0.015 + 0.12 * 0.015 * 2
        density = n_points / (wall_area + table_area + box_area + part_area)
        chunks.append(
            (
                _rect(
                    rng,
                    int(wall_area * density),
                    np.array([0, -0.2, 1.4]),
                    np.array([0.8, 0, 0]),
                    np.array([0, 0.5, 0]),
                ),
                -2,
            )
        )
        chunks.append(
            (
                _rect(
                    rng,
                    int(table_area * density),
                    np.array([0, 0.15, 1.1]),
                    np.array([0.8, 0, 0]),
                    np.array([0, 0, 0.3]),
                ),
                -2,
            )
        )
        chunks.append((_box_front(rng, density, lo, hi), -1))
        chunks.append((_box_front(rng, density, lever_lo, lever_hi), 0))
        handle = [_box_front(rng, density, hbar_lo, hbar_hi)] + [_box_front(rng, density, a, b) for a, b in posts]
        chunks.append((np.concatenate(handle), 1))
        part_names = ("lever", "handle")
    else:
        raise ValueError(f"unknown toy scene {name!r}; choose one of {', '.join(TOY_SCENES)}")
    points = np.concatenate([c for c, _ in chunks])
    labels = np.concatenate([np.full(len(c), lab, np.int32) for c, lab in chunks])
    # drop table points hidden behind the box (rough occlusion) and wall points behind the box
    if name == "box_lever_handle":
        ray = points / points[:, 2:3]
        behind = (points[:, 2] > 1.0) & (labels == -2)
        inside = (np.abs(ray[:, 0]) < 0.2 / 0.9) & (ray[:, 1] > -0.15 / 0.9) & (ray[:, 1] < 0.15 / 0.9)
        keep = ~(behind & inside)
        points, labels = points[keep], labels[keep]
    points = points + rng.normal(0, noise, points.shape)
    points = np.stack([points[:, 0], points[:, 2], -points[:, 1]], axis=1)  # camera → z-up scene frame
    order = rng.permutation(len(points))
    return Scene(f"toy_{name}", points[order].astype(np.float32), labels[order], part_names, np.zeros(3), kind=name)


def two_knobs_scene(n_points: int = 20_000, gap_m: float = 0.12) -> Scene:
    """``panel_knob`` with a second, identical knob ``gap_m`` to its left (−x): labels 0 = the right knob, 1 = the
    left one; for location words ("the left knob"), which must tell identical parts apart."""
    base = toy_scene("panel_knob", n_points)
    knob = base.labels == 0
    shift = np.array([-gap_m, 0.0, 0.0], np.float32)
    pts = np.concatenate([base.points, base.points[knob] + shift])
    labels = np.concatenate([base.labels, np.full(int(knob.sum()), 1, np.int32)])
    return Scene("two_knobs", pts, labels, ("knob_right", "knob_left"), base.sensor_origin)
