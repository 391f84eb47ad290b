"""Panel candidates: large flat parts (drawer fronts, doors, window sashes, lids) that Difference-of-Normals misses.

DoN lights the rims of small parts standing on a body; a door or a drawer front is a flat face bounded by edges
(a step, a gap, a change of normal), too big for the hand-size bounds of the DoN candidates. Here:

1. the smooth points (small-scale ‖Δn̂‖ below ``don_max``) are linked to their neighbours within ``link_eps`` whose
   normals agree within ``normal_deg`` — region growing as connected components of that graph (scipy), so
   an edge or a depth step between two faces cuts them apart;
2. a component is a panel when it is flat (``flat_share`` of its points within ``flat_tol`` of its least-squares
   plane), panel-sized (largest principal extent in [``min_extent``, ``max_extent``]) and not too thin;
3. each panel is offered bare and, when DoN candidates stand on it (a handle on a drawer front), with them
   (the union): the part a joint moves is the panel and its grasp feature together.

The body normal of a panel candidate is the panel's own plane normal (towards the sensor) and its body surface is
the plane itself, so its part frame sits on the panel's face.

    from dme.segmentation.panels import PanelConfig, panel_items
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class PanelConfig:
    """Parameters of :func:`panel_items` (lengths in metres, counts of down-sampled points)."""

    don_max: float = 0.3  # the normal-agreement links do the cutting; this only drops the sharpest edge points
    link_eps: float = 0.006  # 1.5 voxels of the default 4 mm down-sampling
    normal_deg: float = 12.0
    min_points: int = 120
    min_extent: float = 0.07
    max_extent: float = 1.2
    min_width: float = 0.03  # second principal extent: a strip thinner than this is an edge, not a panel
    flat_tol: float = 0.006
    flat_share: float = 0.9
    max_panels: int = 24  # the largest ones; bounds the candidate count on big scenes
    attach_height: float = 0.12  # a DoN candidate counts as standing on a panel up to this height above it
    # two panels meeting at an edge (within fold_gap) at more than fold_deg also make one candidate: an open
    # drawer's front and its box, a door and its edge; at most max_folds of them, the largest
    fold_gap: float = 0.012
    fold_deg: float = 45.0
    max_folds: int = 12


def _principal(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroid, axes as rows in order of decreasing spread, extents along them)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    proj = (points - c) @ vt.T
    return c, vt, proj.max(axis=0) - proj.min(axis=0)


def smooth_regions(
    points: np.ndarray, normals: np.ndarray, don: np.ndarray, config: PanelConfig = PanelConfig()
) -> list[np.ndarray]:
    """Connected regions of smooth points whose neighbouring normals agree (indices into ``points``), largest first,
    each of at least ``min_points``."""
    smooth = np.flatnonzero(don <= config.don_max)
    if smooth.size < config.min_points:
        return []
    pairs = cKDTree(points[smooth]).query_pairs(config.link_eps, output_type="ndarray")
    if len(pairs) == 0:
        return []
    n = normals[smooth]
    agree = np.einsum("ij,ij->i", n[pairs[:, 0]], n[pairs[:, 1]]) > np.cos(np.radians(config.normal_deg))
    pairs = pairs[agree]
    m = smooth.size
    graph = sparse.coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp)
    big = np.flatnonzero(sizes >= config.min_points)
    big = big[np.argsort(-sizes[big], kind="stable")]
    order = np.argsort(comp, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)])
    return [smooth[order[starts[c] : starts[c + 1]]] for c in big]


def panel_items(
    points: np.ndarray,
    normals: np.ndarray,
    don: np.ndarray,
    origin: np.ndarray,
    attachable: Sequence[np.ndarray] = (),
    config: PanelConfig = PanelConfig(),
    up: np.ndarray | None = None,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Panel candidates as (sorted indices into ``points``, unit plane normal towards ``origin``, a point on the
    plane); each panel bare and, if any of ``attachable`` (other candidates' indices) stands on it, with them; and
    pairs of panels folded at an edge (the normal and plane of the more upright one, a face a hand pulls on)."""
    out: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    bare: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    n_panels = 0
    for region in smooth_regions(points, normals, don, config):
        if n_panels >= config.max_panels:
            break
        pts = points[region]
        c, axes, ext = _principal(pts)
        if not (config.min_extent <= ext[0] <= config.max_extent and ext[1] >= config.min_width):
            continue
        normal = axes[2]
        if float(normal @ (origin - c)) < 0:
            normal = -normal
        height = (pts - c) @ normal
        if np.mean(np.abs(height) <= config.flat_tol) < config.flat_share:
            continue
        out.append((np.sort(region), normal, c))
        bare.append(out[-1])
        n_panels += 1
        # the candidates standing on the panel: centroid inside its in-plane footprint, above its face
        lo = ((pts - c) @ axes[:2].T).min(axis=0)
        hi = ((pts - c) @ axes[:2].T).max(axis=0)
        on = []
        for cand in attachable:
            q = points[cand].mean(axis=0) - c
            h = float(q @ normal)
            uv = axes[:2] @ q
            if 0.0 < h <= config.attach_height and np.all(uv >= lo) and np.all(uv <= hi):
                on.append(cand)
        if on:
            out.append((np.union1d(region, np.concatenate(on)), normal, c))
    return out + _folds(points, bare, config, np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float))


def _folds(
    points: np.ndarray,
    panels: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    config: PanelConfig,
    up: np.ndarray,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Unions of two panels that meet at an edge at an angle (see :class:`PanelConfig`), largest first."""
    if len(panels) < 2 or config.max_folds <= 0:
        return []
    trees = [cKDTree(points[r]) for r, _, _ in panels]
    cos_fold = np.cos(np.radians(config.fold_deg))
    found = []
    for i in range(len(panels)):
        for j in range(i + 1, len(panels)):
            (ri, ni, _), (rj, nj, _) = panels[i], panels[j]
            if abs(float(ni @ nj)) > cos_fold:
                continue
            d, _ = trees[i].query(points[rj], k=1, distance_upper_bound=config.fold_gap)
            if not np.isfinite(d).any():
                continue
            upright = i if abs(float(ni @ up)) <= abs(float(nj @ up)) else j
            _, n, c = panels[upright]
            found.append((np.union1d(ri, rj), n, c))
    found.sort(key=lambda it: -it[0].size)
    return found[: config.max_folds]
