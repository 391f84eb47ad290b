"""Panel candidates on a constructed cabinet front: a proud drawer front with a bar handle on a body face."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dme.segmentation.candidates import SegmentationConfig, candidate_iou, generate_candidates
from dme.segmentation.panels import PanelConfig, point_spacing, seam_positions, smooth_regions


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


def test_point_spacing_is_the_grid_step() -> None:
    assert point_spacing(_grid((0, 0.3), (0, 0.3), 0.0, step=0.005)) == pytest.approx(0.005, rel=1e-6)
    assert point_spacing(np.zeros((1, 3))) == 0.0


SPARSE_ORIGIN = np.array([0.1, -1.0, 0.6])


def sparse_door() -> tuple[np.ndarray, np.ndarray]:
    """A 45 × 70 cm door 2 cm proud of a cabinet face, about 1 m from the sensor, sampled every 5.5 mm with
    RealSense-like noise along the rays (σ = 2.5 mm · r²): what a kitchen unit looks like in a 30k-point view."""
    rng = np.random.default_rng(1)
    step = 0.0055
    body = _grid((-0.35, 0.35), (0.0, 0.9), 0.0, step)
    body = body[~((np.abs(body[:, 0]) < 0.225) & (body[:, 2] > 0.1) & (body[:, 2] < 0.8))]
    door = _box_surface(np.array([-0.225, -0.02, 0.1]), np.array([0.225, 0.0, 0.8]), step)
    pts = np.concatenate([body, door])
    ray = pts - SPARSE_ORIGIN
    r = np.linalg.norm(ray, axis=1)
    pts += ray / r[:, None] * rng.normal(scale=0.0025 * r**2)[:, None]
    front = np.zeros(len(pts), bool)
    front[len(body) :] = True
    return pts, front


def test_panels_adapt_to_a_sparse_view() -> None:
    """At 5.5 mm spacing the fixed 6 mm links and 1 cm normals break the door into crumbs; links of 1.6 spacings
    and normals over 3 spacings find it (PanelConfig.link_spacings / normal_spacings)."""
    pts, door = sparse_door()
    origin = SPARSE_ORIGIN
    cfg = SegmentationConfig(remove_planes=False, panels=True, max_points=len(pts))
    fixed = replace(cfg, panel=replace(cfg.panel, link_spacings=0.0, normal_spacings=0.0))
    best = max((candidate_iou(c.indices, door) for c in generate_candidates(pts, origin, cfg).candidates), default=0)
    old = max((candidate_iou(c.indices, door) for c in generate_candidates(pts, origin, fixed).candidates), default=0)
    assert best >= 0.8
    assert old < 0.5


def test_panels_are_bounded_in_number() -> None:
    pts, _, _ = cabinet()
    for extra in ({"strips": ()}, {"max_extra": 0}):  # no strips offered, or none allowed
        cfg = replace(SegmentationConfig(remove_planes=False), panels=True, panel=PanelConfig(max_panels=1, **extra))
        out = generate_candidates(pts, ORIGIN, cfg).candidates
        assert sum(c.scale == len(cfg.scales) for c in out) <= 2  # one panel, bare and with what stands on it
    cfg = replace(SegmentationConfig(remove_planes=False), panels=True, panel=PanelConfig(max_panels=1, max_extra=3))
    out = generate_candidates(pts, ORIGIN, cfg).candidates
    assert sum(c.scale == len(cfg.scales) for c in out) <= 2 + 2 * 3  # + 3 strips, each bare and with the handle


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


def flush_chest(gap: float = 0.003, step: float = 0.0015) -> tuple[np.ndarray, list[np.ndarray]]:
    """(points, drawer masks): three 40 × 8 cm drawer fronts flush in one face (y = 0), stacked with ``gap`` mm
    gaps whose returns come from 3 cm behind the face; a sensor-like grid of ``step`` spacing, holes, depth noise."""
    rng = np.random.default_rng(1)
    face = _grid((-0.2, 0.2), (0.0, 0.24 + 2 * gap), 0.0, step)
    z = face[:, 2]
    which = np.full(len(face), -1)
    for k in range(3):
        lo = k * (0.08 + gap)
        which[(z >= lo) & (z < lo + 0.08)] = k
    in_gap = which < 0
    face[in_gap, 1] = 0.03  # the rays through a gap hit the carcass behind
    keep = rng.random(len(face)) > 0.05  # scattered lost returns
    face, which = face[keep], which[keep]
    face[:, 1] += rng.normal(scale=0.0008, size=len(face))
    body = _grid((-0.3, 0.3), (-0.1, -0.01), 0.02, step)  # the plinth below the drawers, 2 cm recessed
    pts = np.concatenate([face, body])
    labels = np.concatenate([which, np.full(len(body), -1)])
    return pts, [labels == k for k in range(3)]


def test_seams_split_flush_drawer_fronts() -> None:
    pts, drawers = flush_chest()
    cfg = replace(SegmentationConfig(remove_planes=False), panels=True)
    out = generate_candidates(pts, np.array([0.1, -1.0, 0.4]), cfg).candidates
    for k, mask in enumerate(drawers):
        assert max(candidate_iou(c.indices, mask) for c in out) >= 0.8, f"drawer {k}"
    # without seams the 3 mm gaps close at the 4 mm down-sampling: one panel holds all three fronts
    flat = replace(cfg, panel=PanelConfig(seams=False, strips=()))
    merged = generate_candidates(pts, np.array([0.1, -1.0, 0.4]), flat).candidates
    assert max(candidate_iou(c.indices, drawers[1]) for c in merged) < 0.5


def test_no_seams_on_a_plain_panel_with_holes() -> None:
    rng = np.random.default_rng(2)
    face = _grid((-0.2, 0.2), (0.0, 0.3), 0.0, 0.0015)
    face = face[rng.random(len(face)) > 0.2]  # a fifth of the returns lost, scattered
    holes = np.linalg.norm(face[:, [0, 2]] - np.array([0.05, 0.15]), axis=1) < 0.006  # a 12 mm hole
    face = face[~holes]
    assert seam_positions(face[:, 2], 0.0015 / np.sqrt(0.8)) == []
    assert seam_positions(face[:, 0], 0.0015 / np.sqrt(0.8)) == []
    # a seam: a 3 mm line without returns across the panel
    cut = face[np.abs(face[:, 2] - 0.12) > 0.0015]
    (found,) = seam_positions(cut[:, 2], 0.0015 / np.sqrt(0.8))
    assert abs(found - 0.12) < 0.002


def test_equal_strips_cut_fronts_that_meet_without_a_gap() -> None:
    """Fronts modelled as one face (no gap at all, as some appliance meshes are): no seam can be seen, so the
    equal-strip hypotheses offer each third of the face."""
    pts, drawers = flush_chest(gap=0.0)
    cfg = replace(SegmentationConfig(remove_planes=False), panels=True)
    out = generate_candidates(pts, np.array([0.1, -1.0, 0.4]), cfg).candidates
    for k, mask in enumerate(drawers):
        assert max(candidate_iou(c.indices, mask) for c in out) >= 0.8, f"drawer {k}"
    none = replace(cfg, panel=PanelConfig(strips=()))
    merged = generate_candidates(pts, np.array([0.1, -1.0, 0.4]), none).candidates
    assert max(candidate_iou(c.indices, drawers[1]) for c in merged) < 0.5
