"""Panel candidates on a constructed cabinet front: a proud drawer front with a bar handle on a body face."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dme.segmentation.candidates import SegmentationConfig, candidate_iou, generate_candidates
from dme.segmentation.panels import PanelConfig, smooth_regions


def _grid(x: tuple[float, float], z: tuple[float, float], y: float, step: float = 0.003) -> np.ndarray:
    xs, zs = np.meshgrid(np.arange(*x, step), np.arange(*z, step), indexing="ij")
    return np.stack([xs.ravel(), np.full(xs.size, y), zs.ravel()], axis=1)


def _box_surface(lo: np.ndarray, hi: np.ndarray, step: float = 0.003) -> np.ndarray:
    """Points on the faces of an axis-aligned box that face −y, ±x and +z (what a sensor in front sees)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    faces = [_grid((x0, x1), (z0, z1), y0, step)]
    ys, zs = np.meshgrid(np.arange(y0, y1, step), np.arange(z0, z1, step), indexing="ij")
    for x in (x0, x1):
        faces.append(np.stack([np.full(ys.size, x), ys.ravel(), zs.ravel()], axis=1))
    xs, ys = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step), indexing="ij")
    faces.append(np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z1)], axis=1))
    return np.concatenate(faces)


def cabinet() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, drawer-front mask, handle mask): body face y = 0; drawer front 1.5 cm proud; handle 3 cm proud."""
    rng = np.random.default_rng(0)
    body = _grid((-0.3, 0.3), (0.0, 0.6), 0.0)
    inside = (np.abs(body[:, 0]) < 0.2) & (body[:, 2] > 0.35) & (body[:, 2] < 0.55)
    body = body[~inside]
    front = _box_surface(np.array([-0.2, -0.015, 0.35]), np.array([0.2, 0.0, 0.55]))
    handle = _box_surface(np.array([-0.06, -0.045, 0.44]), np.array([0.06, -0.015, 0.46]), step=0.002)
    pts = np.concatenate([body, front, handle])
    pts += rng.normal(scale=0.0005, size=pts.shape)
    labels = np.concatenate([np.zeros(len(body)), np.ones(len(front)), np.full(len(handle), 2)])
    return pts, labels == 1, labels == 2


ORIGIN = np.array([0.15, -0.9, 0.8])


def test_smooth_regions_split_at_steps() -> None:
    pts = np.concatenate([_grid((0, 0.3), (0, 0.3), 0.0), _grid((0.1, 0.2), (0.1, 0.2), -0.02)])
    pts = pts[~((pts[:, 1] == 0.0) & (np.abs(pts[:, 0] - 0.15) < 0.05) & (np.abs(pts[:, 2] - 0.15) < 0.05))]
    normals = np.tile([0.0, -1.0, 0.0], (len(pts), 1))
    regions = smooth_regions(pts, normals, np.zeros(len(pts)), PanelConfig(min_points=50))
    assert len(regions) == 2
    assert {len(r) for r in regions} == {int(np.sum(pts[:, 1] == 0.0)), int(np.sum(pts[:, 1] < -0.01))}


def test_panels_find_the_drawer_front_with_and_without_its_handle() -> None:
    pts, front, handle = cabinet()
    base = SegmentationConfig(remove_planes=False)
    without = generate_candidates(pts, ORIGIN, base).candidates
    with_panels = generate_candidates(pts, ORIGIN, replace(base, panels=True)).candidates
    drawer = front | handle
    assert max(candidate_iou(c.indices, drawer) for c in with_panels) >= 0.7  # front face + handle, not the sides
    assert max(candidate_iou(c.indices, front) for c in with_panels) >= 0.8
    # the hand-size DoN candidates alone cannot cover a 40 cm drawer front
    assert max((candidate_iou(c.indices, drawer) for c in without), default=0.0) < 0.5
    # the handle is still a candidate of its own
    assert max(candidate_iou(c.indices, handle) for c in with_panels) >= 0.5
    # a panel's frame sits on its face: z along the outward normal (−y here)
    panel = max(with_panels, key=lambda c: candidate_iou(c.indices, front))
    assert panel.frame[:3, 2] @ np.array([0.0, -1.0, 0.0]) > 0.95


def test_panels_are_bounded_in_number() -> None:
    pts, _, _ = cabinet()
    cfg = replace(SegmentationConfig(remove_planes=False), panels=True, panel=PanelConfig(max_panels=1))
    out = generate_candidates(pts, ORIGIN, cfg).candidates
    assert sum(c.scale == len(cfg.scales) for c in out) <= 2  # one panel, bare and with what stands on it


def test_folded_panels_give_an_open_drawer() -> None:
    """An open drawer seen from above the front: its front and the top of its box meet at an edge."""
    front = _grid((-0.2, 0.2), (0.3, 0.5), -0.3)  # the front, pulled out 30 cm (normal −y)
    xs, ys = np.meshgrid(np.arange(-0.2, 0.2, 0.003), np.arange(-0.3, 0.0, 0.003), indexing="ij")
    box_top = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.5)], axis=1)  # normal +z
    body = _grid((-0.35, 0.35), (0.0, 0.8), 0.0)
    body = body[~((np.abs(body[:, 0]) < 0.2) & (body[:, 2] > 0.3) & (body[:, 2] < 0.5))]
    pts = np.concatenate([body, front, box_top])
    drawer = np.concatenate([np.zeros(len(body), bool), np.ones(len(front) + len(box_top), bool)])
    cfg = replace(SegmentationConfig(remove_planes=False), panels=True)
    out = generate_candidates(pts, np.array([0.1, -1.2, 1.2]), cfg).candidates
    best = max(out, key=lambda c: candidate_iou(c.indices, drawer))
    assert candidate_iou(best.indices, drawer) >= 0.8
    assert best.frame[:3, 2] @ np.array([0.0, -1.0, 0.0]) > 0.95  # framed on the upright face, the front
