"""Panel candidates: large flat parts (drawer fronts, doors, window sashes, lids) that Difference-of-Normals misses.

DoN lights the rims of small parts standing on a body; a door or a drawer front is a flat face bounded by edges
(a step, a gap, a change of normal), too big for the hand-size bounds of the DoN candidates. Here:

1. the smooth points (small-scale ‖Δn̂‖ below ``don_max``) are linked to their neighbours within ``link_eps`` whose
   normals agree within ``normal_deg`` — region growing as connected components of that graph (scipy), so
   an edge or a depth step between two faces cuts them apart; in a sparse view (a kitchen unit in a 30k-point
   cloud) the links reach ``link_spacings`` median point spacings and the normals come from ``normal_spacings`` of
   them, whichever is larger;
2. a component is a panel when it is flat (``flat_share`` of its points within ``flat_tol`` of its least-squares
   plane), panel-sized (largest principal extent in [``min_extent``, ``max_extent``]) and not too thin;
3. seams (``seams``, needs the full-resolution points): flush fronts — a chest of drawers, a pair of doors —
   meet at 2–3 mm gaps that the 4 mm down-sampling closes, so one region holds several fronts. In the full-resolution
   points of a panel, a gap is a line with (almost) no returns on the panel's face: along each in-plane axis
   (horizontal and vertical for an upright face, the principal axes for a level one) the points are counted in a
   window of ``seam_window`` point spacings sliding along the axis; a seam is where the count falls below
   ``seam_ratio`` of its running median over ``seam_context``, no wider than ``seam_max_width``. The pieces between
   seams (and, with seams along both axes, the cells) are offered as panels too, beside the whole region;
   fronts that meet without any gap (a cabinet modelled as one face) have no seam to find: the largest
   ``strip_panels`` upright panels without one are also cut into ``strips`` equal horizontal strips (the drawers
   of a chest are most often equal), and ranking (the location words) picks among them;
4. each panel is offered bare and, when DoN candidates stand on it (a handle on a drawer front), with them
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
from scipy.ndimage import median_filter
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
    # seams between flush fronts (step 3 above)
    seams: bool = True
    seam_window: float = 1.2  # the sliding window, in median point spacings (below a 3 mm gap at 1 m on a D435)
    seam_ratio: float = 0.35  # a seam: the window holds less than this share of the running median count
    seam_context: float = 0.04  # m, the running median's span
    seam_max_width: float = 0.012  # m; a wider empty band is a hole or a shadow, not a seam
    seam_min_piece: float = 0.03  # m; no piece narrower than this (nor a seam this close to the panel's edge)
    max_pieces: int = 8  # per panel (the largest)
    max_extra: int = 40  # seam pieces and strips in all (they do not count against max_panels)
    # fronts flush without a visible gap (step 3 above): the largest strip_panels upright panels without seams are
    # also cut into equal horizontal strips, for each count in strips
    strips: tuple[int, ...] = (2, 3, 4)
    strip_panels: int = 4
    # sparse views (a kitchen unit in a 30k-point view, its points 4–8 mm apart after down-sampling): the links reach
    # at least link_spacings median point spacings, and the caller estimates the normals over at least
    # normal_spacings of them (candidates.py); 0: the fixed link_eps and the scale's radius
    link_spacings: float = 1.6
    normal_spacings: float = 3.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "strips", tuple(int(n) for n in self.strips))  # a JSON list read back


def _principal(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centroid, axes as rows in order of decreasing spread, extents along them)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    proj = (points - c) @ vt.T
    return c, vt, proj.max(axis=0) - proj.min(axis=0)


def point_spacing(points: np.ndarray, sample: int = 4000, tree: cKDTree | None = None) -> float:
    """Median distance from a point to its nearest neighbour (m), over an even sample of ``points`` (``tree``: a
    KD-tree of ``points`` already built)."""
    if len(points) < 2:
        return 0.0
    tree = cKDTree(points) if tree is None else tree
    idx = np.linspace(0, len(points) - 1, min(sample, len(points))).round().astype(np.int64)
    d, _ = tree.query(points[idx], k=2)
    return float(np.median(d[:, 1]))


def smooth_regions(
    points: np.ndarray,
    normals: np.ndarray,
    don: np.ndarray,
    config: PanelConfig = PanelConfig(),
    link_eps: float | None = None,
) -> list[np.ndarray]:
    """Connected regions of smooth points whose neighbouring normals agree (indices into ``points``), largest first,
    each of at least ``min_points``; neighbours within ``link_eps`` (default ``config.link_eps``)."""
    smooth = np.flatnonzero(don <= config.don_max)
    if smooth.size < config.min_points:
        return []
    eps = config.link_eps if link_eps is None else link_eps
    pairs = cKDTree(points[smooth]).query_pairs(eps, output_type="ndarray")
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
    dense: tuple[np.ndarray, np.ndarray] | None = None,
    spacing: float = 0.0,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Panel candidates as (sorted indices into ``points``, unit plane normal towards ``origin``, a point on the
    plane); each panel bare and, if any of ``attachable`` (other candidates' indices) stands on it, with them; and
    pairs of panels folded at an edge (the normal and plane of the more upright one, a face a hand pulls on).
    ``dense``: the full-resolution cloud and, per row, the index into ``points`` of its voxel (−1: dropped); with it
    (and ``config.seams``) regions holding several flush fronts are also cut at their seams. ``spacing``: the
    points' median spacing (:func:`point_spacing`), the links reach ``link_spacings`` of it when that is more than
    ``link_eps``."""
    up_v = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    out: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    bare: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    n_panels = n_extra = 0
    link = max(config.link_eps, config.link_spacings * spacing)
    queue = [(r, True) for r in smooth_regions(points, normals, don, config, link)]
    while queue:
        region, whole = queue.pop(0)
        if whole and n_panels >= config.max_panels:
            break
        if not whole and n_extra >= config.max_extra:
            continue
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
        if whole:
            pieces = split_at_seams(points, region, c, normal, dense, config, up_v) if dense and config.seams else []
            if not pieces and n_panels < config.strip_panels:
                pieces = equal_strips(points, region, normal, config, up_v)
            queue[:0] = [(piece, False) for piece in pieces]
        out.append((np.sort(region), normal, c))
        if whole:  # folds join whole panels (an open drawer's front and box), not their pieces
            bare.append(out[-1])
        n_panels += whole
        n_extra += not whole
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
    return out + _folds(points, bare, config, up_v)


def _face_axes(normal: np.ndarray, points: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(2, 3) in-plane axes to look for seams along: horizontal and vertical on an upright face (fronts and doors
    are cut along gravity), the principal axes of the points on a level one."""
    v = up - (up @ normal) * normal
    if np.linalg.norm(v) > 0.3:
        v = v / np.linalg.norm(v)
        return np.stack([np.cross(v, normal), v])
    q = points - points.mean(axis=0)
    q = q - np.outer(q @ normal, normal)
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    return vt[:2]


def equal_strips(
    points: np.ndarray,
    region: np.ndarray,
    normal: np.ndarray,
    config: PanelConfig = PanelConfig(),
    up: np.ndarray | None = None,
) -> list[np.ndarray]:
    """An upright panel (``region``: indices into ``points``) cut into ``n`` equal horizontal strips for each ``n``
    in ``config.strips``, each strip at least ``seam_min_piece`` tall; [] for a level panel."""
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    v = up - (up @ normal) * normal
    if np.linalg.norm(v) <= 0.7:
        return []
    h = points[region] @ (v / np.linalg.norm(v))
    lo, hi = float(h.min()), float(h.max())
    pieces = []
    for n in config.strips:
        if (hi - lo) / n < config.seam_min_piece:
            continue
        cell = np.minimum(((h - lo) / (hi - lo) * n).astype(np.int64), n - 1)
        pieces += [region[cell == k] for k in range(n) if np.count_nonzero(cell == k) >= config.min_points]
    return pieces


def seam_positions(t: np.ndarray, spacing: float, config: PanelConfig = PanelConfig()) -> list[float]:
    """Positions along an axis where the points' coordinates ``t`` leave a seam (see the module docstring)."""
    if t.size < 2 * config.min_points or spacing <= 0:
        return []
    t = np.sort(t)
    lo, hi = t[0] + config.seam_min_piece, t[-1] - config.seam_min_piece
    if hi <= lo:
        return []
    step = spacing / 4
    grid = np.arange(lo, hi, step)
    half = config.seam_window * spacing / 2
    counts = np.searchsorted(t, grid + half) - np.searchsorted(t, grid - half)
    span = max(3, round(config.seam_context / step) | 1)
    base = median_filter(counts.astype(np.float64), size=span, mode="nearest")
    low = counts < config.seam_ratio * np.maximum(base, 1.0)
    cuts = []
    starts = np.flatnonzero(low & ~np.concatenate([[False], low[:-1]]))
    ends = np.flatnonzero(low & ~np.concatenate([low[1:], [False]]))
    for a, b in zip(starts, ends, strict=True):
        if (b - a) * step <= config.seam_max_width:
            cuts.append(float(grid[a + int(np.argmin(counts[a : b + 1]))]))
    kept: list[float] = []
    for x in cuts:  # pieces at least seam_min_piece wide
        if not kept or x - kept[-1] >= config.seam_min_piece:
            kept.append(x)
    return kept


def split_at_seams(
    points: np.ndarray,
    region: np.ndarray,
    c: np.ndarray,
    normal: np.ndarray,
    dense: tuple[np.ndarray, np.ndarray],
    config: PanelConfig = PanelConfig(),
    up: np.ndarray | None = None,
) -> list[np.ndarray]:
    """The pieces of a panel region (indices into ``points``) between the seams of its full-resolution points,
    largest first, at most ``config.max_pieces``; [] without seams."""
    full, voxel_of = dense
    member = np.zeros(len(points) + 1, bool)  # the extra last entry: rows whose voxel was dropped (−1)
    member[region] = True
    rows = np.flatnonzero(member[voxel_of])
    face = full[rows]
    face = face[np.abs((face - c) @ normal) <= config.flat_tol]  # returns from inside a gap lie behind the face
    if len(face) < 2 * config.min_points:
        return []
    probe = np.random.default_rng(0).choice(len(face), min(len(face), 2000), replace=False)
    d, _ = cKDTree(face).query(face[probe], k=2)  # the point spacing: median distance to the nearest other point
    spacing = float(np.median(d[:, 1]))
    axes = _face_axes(normal, face, np.array([0.0, 0.0, 1.0]) if up is None else up)
    uv = (points[region] - c) @ axes.T
    bins = []
    for k in range(2):
        cuts = seam_positions((face - c) @ axes[k], spacing, config)
        bins.append(np.digitize(uv[:, k], cuts) if cuts else None)
    if bins[0] is None and bins[1] is None:
        return []
    labels = [b for b in bins if b is not None]
    if len(labels) == 2:
        labels.append(labels[0] * (labels[1].max() + 1) + labels[1])  # the cells
    pieces = []
    for lab in labels:
        for v in np.unique(lab):
            piece = region[lab == v]
            if piece.size >= config.min_points:
                pieces.append(piece)
    pieces.sort(key=lambda p: -p.size)
    return pieces[: config.max_pieces]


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
