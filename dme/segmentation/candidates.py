"""Part candidates from a raw scene: Difference-of-Normals over-segmentation (docs/method.md §3, "Multiple
segmentations").

    from dme.segmentation.candidates import SegmentationConfig, generate_candidates
    result = generate_candidates(scene.points, sensor_origin=scene.sensor_origin)
    for c in result.candidates:
        c.indices   # rows of the INPUT cloud (for IoU against labels and for the service's mask)
        c.frame     # T_scene_part 4×4 (see dme/segmentation/frames.py)

Pipeline (Open3D where it has the operation, numpy for what it lacks):

1. voxel down-sampling (numpy, the same voxel averaging as Open3D's ``voxel_down_sample`` but keeping the
   input→voxel map, which Open3D only offers as slow per-voxel lists);
2. optional removal of background planes (walls, tables): RANSAC (numpy, seeded: Open3D's multi-threaded
   ``segment_plane`` is not repeatable run to run); a plane is removed only
   when it is big and the rest of the scene lies on its sensor side (so the appliance's own panels stay; see
   :func:`remove_dominant_planes`);
3. normals at a small and a large radius (Open3D ``estimate_normals``), oriented towards the sensor
   (``orient_normals_towards_camera_location``); with ``don_spacings`` > 0, a scale whose small radius spans fewer
   median point spacings than that (a sparse view: a kitchen unit in a 30k-point cloud) has its radii and
   clustering distance scaled up until it does (:func:`sparse_scales`), so its normals do not follow the noise
   (when the wider radii find no part at all, the fixed ones are used instead);
4. Difference of Normals Δn̂ = (n̂_s − n̂_l)/2 (Ioannou et al. 2012); points with ‖Δn̂‖ > threshold are kept;
5. Euclidean clustering = Open3D ``cluster_dbscan(eps, min_points=1)`` + our own min/max cluster sizes;
6. completion: DoN lights the rims and sides of a part, not always its flat top, so each cluster is completed with the
   points inside its footprint that stand above the body surface around it (the surface fitted to the ring of
   neighbouring low-DoN points); that ring also gives the body normal used for the part frame;
7. removal of segments too big (or too small) for a hand: extent along principal axes > ``max_extent`` (25 cm);
8. two parameter sets (``scales``) run on the same normals cache; near-identical candidates (IoU ≥ ``dedup_iou``)
   are merged, keeping the first;
9. optional (``panels``): large flat parts — drawer fronts, doors, sashes — as smooth regions cut at steps and
   normal changes, at the seams of the full-resolution points and into equal horizontal strips, bare and with the
   candidates standing on them (:mod:`.panels`);
10. every candidate is mapped back to the rows of the input cloud, and gets a part frame (:mod:`.frames`).

Run the tests: ``pytest tests/segmentation/test_candidates.py``; timing: ``python benchmarks/bench_segmentation.py``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np
import open3d as o3d
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from dme.geometry.pointcloud_io import DEFAULT_MAX_POINTS, validate_point_cloud
from dme.segmentation.frames import part_frame
from dme.segmentation.panels import PanelConfig, panel_items, point_spacing

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

_COS_20 = float(np.cos(np.radians(20.0)))
_Item = tuple[int, np.ndarray, np.ndarray, np.ndarray | None]  # (scale, kept-cloud indices, body normal, surface)


@dataclass(frozen=True)
class ScaleParams:
    """One DoN parameter set: the two normal radii (m), the ‖Δn̂‖ threshold and the clustering distance (m)."""

    radius_small: float
    radius_large: float
    don_threshold: float
    cluster_eps: float


@dataclass(frozen=True)
class SegmentationConfig:
    """Parameters of :func:`generate_candidates` (lengths in metres; point counts after down-sampling)."""

    voxel_size: float = 0.004
    remove_planes: bool = True
    max_planes: int = 3
    plane_distance: float = 0.008
    # a background plane's inlier band widens with the depth noise: max(plane_distance, plane_noise_k · σ(r)),
    # σ(r) = plane_noise_1m · r² at range r from the sensor (RealSense-like 2.5 mm at 1 m, as in
    # docs/real-scenes.md and the scene benchmark's sensor; 0 = a fixed band)
    plane_noise_1m: float = 0.0025
    plane_noise_k: float = 2.5
    # drop DoN candidates that stand less than patch_noise_k · σ(r) above their body surface (median height): flat
    # patches of a noisy surface, where the small-radius normals follow the noise (needs plane_noise_1m > 0; 0 = off)
    patch_noise_k: float = 0.0
    plane_min_fraction: float = 0.15
    plane_min_extent: float = 0.3
    plane_behind_fraction: float = (
        0.9  # share of the other points that must lie on the sensor side of a background plane
    )
    plane_iterations: int = 150
    plane_sample: int = 4000  # RANSAC runs on at most this many points; inliers are then taken over all points
    scales: tuple[ScaleParams, ...] = (
        ScaleParams(radius_small=0.010, radius_large=0.040, don_threshold=0.20, cluster_eps=0.009),
        ScaleParams(radius_small=0.016, radius_large=0.070, don_threshold=0.15, cluster_eps=0.013),
    )
    # sparse views: each scale's radii and clustering distance grow so the small radius spans at least
    # don_spacings median point spacings (normals over too few neighbours follow the depth noise); 0 = fixed
    don_spacings: float = 0.0
    max_nn_small: int = 30
    max_nn_large: int = 60
    large_cells: float = 4.0  # large-radius normals are estimated on cells of radius_large / large_cells
    min_cluster_points: int = 12
    max_cluster_points: int = 6000
    min_extent: float = 0.015
    max_extent: float = 0.25  # "too big for a hand"
    fill: bool = True
    nested: bool = True  # also parts standing on a raised body element (a toggle on its switch plate)
    nested_min_extent: float = 0.04
    region_grow: bool = True  # also keep each candidate grown over the connected raised points (step 6)
    merge_pass: bool = True  # re-cluster the completed clusters together (see the module docstring, step 6)
    fill_margin: float = 0.025
    fill_height: float = 0.004
    dedup_iou: float = 0.8
    panels: bool = (
        False  # also large flat parts (drawer fronts, doors, sashes; :mod:`.panels`), with what stands on them
    )
    panel: PanelConfig = field(default_factory=PanelConfig)
    max_points: int = DEFAULT_MAX_POINTS
    threads: int = 2
    seed: int = 0
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)  # scene up axis, for the part frame (frames.py)
    user_right: tuple[float, float, float] | None = None  # None: from the view direction


def segmentation_config_from_dict(d: dict) -> SegmentationConfig:
    """The inverse of ``dataclasses.asdict`` of a :class:`SegmentationConfig` (as stored in JSON); keys missing
    from ``d`` take their defaults, unknown keys are refused."""
    d = dict(d)
    unknown = set(d) - set(SegmentationConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"segmentation config: unknown keys {sorted(unknown)}")
    if "scales" in d:
        d["scales"] = tuple(ScaleParams(**s) for s in d["scales"])
    if "panel" in d:
        d["panel"] = PanelConfig(**d["panel"])
    for k in ("up", "user_right"):
        if d.get(k) is not None:
            d[k] = tuple(float(v) for v in d[k])
    return SegmentationConfig(**d)


@dataclass(frozen=True, eq=False)
class Candidate:
    """One part candidate: rows of the input cloud, their points (scene frame) and the part frame T_scene_part."""

    indices: np.ndarray  # (m,) int64 rows of the input cloud, sorted
    points: np.ndarray  # (m, 3) float32, scene frame
    frame: np.ndarray  # (4, 4) T_scene_part
    body_normal: np.ndarray  # (3,) unit normal of the body surface behind the candidate, towards the sensor
    scale: int  # index of the parameter set that produced it (len(scales): a panel)
    voxels: np.ndarray = field(repr=False)  # (k,) indices into the down-sampled cloud
    panel: bool = False  # from the panel step (a flat face, :mod:`.panels`), not a Difference-of-Normals cluster

    def __len__(self) -> int:
        return int(self.indices.shape[0])

    def part_points(self) -> np.ndarray:
        """The candidate's points in its own part frame."""
        R, t = self.frame[:3, :3], self.frame[:3, 3]
        return ((self.points - t) @ R).astype(np.float32)


@dataclass(eq=False)
class SegmentationResult:
    candidates: list[Candidate]
    sensor_origin: np.ndarray
    down_points: np.ndarray  # (M, 3) down-sampled cloud
    down_index: np.ndarray  # (N,) input row → down-sampled point
    kept: np.ndarray  # (M,) bool: not removed as a dominant plane
    timings: dict[str, float]  # seconds per stage


# --------------------------------------------------------------------------------------------------------------
# helpers


@contextmanager
def _timed(timings: dict[str, float], name: str) -> Iterator[None]:
    t0 = time.perf_counter()
    yield
    timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0


def pin_threads(n: int) -> None:
    """Cap Open3D's (and OpenMP's, for libraries started later) worker threads at ``n``."""
    os.environ.setdefault("OMP_NUM_THREADS", str(n))
    o3d.utility.set_max_threads(n) if hasattr(o3d.utility, "set_max_threads") else None


def voxel_downsample(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Average the points of each ``voxel``-sized cell → (M,3) centroids and the (N,) input→cell map.

    Same cells and averages as Open3D's ``voxel_down_sample`` (tested), in a deterministic order.
    """
    p = np.asarray(points, dtype=np.float64)
    lo = p.min(axis=0) - voxel * 0.5
    key = np.floor((p - lo) / voxel).astype(np.int64)
    dims = key.max(axis=0) + 1
    flat = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]
    _, inv, counts = np.unique(flat, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    sums = np.zeros((counts.size, 3))
    for k in range(3):
        sums[:, k] = np.bincount(inv, weights=p[:, k], minlength=counts.size)
    return sums / counts[:, None], inv


def estimate_sensor_origin(points: np.ndarray) -> np.ndarray:
    """A sensor position when none is given.

    Point clouds in the sensor frame (Kinect, Kinect Fusion exports) have the camera at the origin, outside the
    cloud's bounding box: then the origin is returned. Otherwise the scene is taken to follow the synthetic scenes'
    convention (z up, the user at −y) and the sensor to stand 1 m + the cloud's extent in front of (−y) and half
    that above the centroid.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    if np.any(lo > 0) or np.any(hi < 0):
        return np.zeros(3)
    centre = points.mean(axis=0).astype(np.float64)
    d = 1.0 + float((hi - lo).max())
    return centre + np.array([0.0, -d, 0.5 * d])


def _pcd(points: np.ndarray) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))


def _normals(pcd: o3d.geometry.PointCloud, radius: float, max_nn: int, origin: np.ndarray) -> np.ndarray:
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    pcd.orient_normals_towards_camera_location(origin.astype(np.float64))
    return np.asarray(pcd.normals).copy()


def ransac_plane(
    points: np.ndarray,
    distance: float,
    iterations: int,
    rng: np.random.Generator,
    refine: bool = True,
    score_points: int = 2000,
) -> tuple[np.ndarray, float]:
    """The plane with most inliers (``|n·p + d| < distance``) among ``iterations`` random 3-point hypotheses, refined
    by a least-squares fit to its inliers: ``(unit normal, d)``.

    Replaces Open3D's ``segment_plane``, whose multi-threaded RANSAC returns different planes from run to run even
    with ``o3d.utility.random.seed`` set (measured on Open3D 0.20: 4 of 5 repeats differed on some scenes). Here
    all hypotheses are drawn from ``rng`` up front and scored in one vectorised pass, so the result depends on the
    seed only; ties go to the first hypothesis.
    """
    p = np.asarray(points, np.float64)
    n_pts = len(p)
    if n_pts < 3:
        return np.array([0.0, 0.0, 1.0]), 0.0
    tri = rng.integers(0, n_pts, (iterations, 3))  # (H, 3); repeated points give a zero normal and are dropped
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    normals = np.cross(b - a, c - a)
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-12
    if not ok.any():
        return np.array([0.0, 0.0, 1.0]), float(-p[:, 2].mean())
    normals, a = normals[ok] / norm[ok, None], a[ok]
    ds = -np.sum(normals * a, axis=1)
    # hypotheses are scored on ≤ score_points of the points (float32, no BLAS for these thin products: BLAS threads
    # cost more than the work); the winner is refined on all of them
    q = p[rng.choice(n_pts, score_points, replace=False)] if n_pts > score_points else p
    q32, n32, d32 = q.astype(np.float32), normals.astype(np.float32), ds.astype(np.float32)
    counts = np.zeros(len(normals), np.int64)
    for lo in range(0, len(normals), 64):  # (64, N) distance blocks keep memory small
        nb = n32[lo : lo + 64]
        dist = nb[:, 0:1] * q32[None, :, 0] + nb[:, 1:2] * q32[None, :, 1] + nb[:, 2:3] * q32[None, :, 2]
        counts[lo : lo + 64] = (np.abs(dist + d32[lo : lo + 64, None]) < distance).sum(axis=1)
    best = int(np.argmax(counts))
    n, d = normals[best], float(ds[best])
    if refine:
        inl = p[np.abs(p @ n + d) < distance]
        if len(inl) >= 3:
            centre = inl.mean(axis=0)
            _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
            m = vt[2] if float(vt[2] @ n) >= 0 else -vt[2]
            n, d = m, float(-m @ centre)
    return n, d


def remove_dominant_planes(
    points: np.ndarray,
    config: SegmentationConfig,
    sensor_origin: np.ndarray | None = None,
    planes_out: list[tuple[np.ndarray, float]] | None = None,
) -> np.ndarray:
    """(M,) bool mask of points NOT on a background plane (wall, table), by RANSAC (:func:`ransac_plane`).

    The largest planes are found one after the other; a plane counts as background when it is big enough
    (``plane_min_fraction`` of the points, ``plane_min_extent`` wide) and at least ``plane_behind_fraction`` of the
    other points lie on its sensor side — everything stands on a table or in front of a wall, while the appliance's
    own front or top face has the rest of the body behind it. A plane that is not background is kept and excluded
    from the next RANSAC round. The removed planes (unit normal towards the sensor, offset) are appended to
    ``planes_out``.
    """
    keep = np.ones(len(points), bool)
    if not config.remove_planes:
        return keep
    origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
    rng = np.random.default_rng(config.seed)
    band = np.maximum(config.plane_distance, config.plane_noise_k * depth_noise(points, origin, config))  # per point
    searchable = np.ones(len(points), bool)
    removed = 0
    for _ in range(config.max_planes + 2):  # up to two non-background planes may come first
        if removed >= config.max_planes:
            break
        idx = np.nonzero(searchable)[0]
        if idx.size < 100:
            break
        sample = idx if idx.size <= config.plane_sample else rng.choice(idx, config.plane_sample, replace=False)
        normal, d = ransac_plane(points[sample], config.plane_distance, config.plane_iterations, rng)
        if normal @ origin + d < 0:  # orient the plane's normal towards the sensor
            normal, d = -normal, -d
        signed = points @ normal + d
        on_plane = searchable & (np.abs(signed) < band)
        inliers = np.flatnonzero(on_plane)
        if inliers.size < config.plane_min_fraction * np.count_nonzero(keep):
            break
        searchable[inliers] = False
        pts = points[inliers]
        wide = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) >= config.plane_min_extent
        others = keep & ~on_plane
        in_front = float(np.mean(signed[others] > -band[others])) if others.any() else 1.0
        if wide and in_front >= config.plane_behind_fraction:
            keep[inliers] = False
            removed += 1
            if planes_out is not None:
                planes_out.append((normal, d))
    return keep


def principal_extent(points: np.ndarray) -> float:
    """Largest side of the principal-axes bounding box of ``points`` (m)."""
    if len(points) < 2:
        return 0.0
    c = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    proj = c @ vt.T
    return float((proj.max(axis=0) - proj.min(axis=0)).max())


# --------------------------------------------------------------------------------------------------------------
# the pipeline


def generate_candidates(
    points: np.ndarray,
    sensor_origin: np.ndarray | None = None,
    config: SegmentationConfig | None = None,
    timings: dict[str, float] | None = None,
) -> SegmentationResult:
    """Over-segment a scene into part candidates (see the module docstring); ``points`` (N,3) in the scene frame."""
    cfg = config or SegmentationConfig()
    pin_threads(cfg.threads)
    t: dict[str, float] = {} if timings is None else timings
    pts = validate_point_cloud(points, cfg.max_points, "scene point cloud")
    origin = estimate_sensor_origin(pts) if sensor_origin is None else np.asarray(sensor_origin, np.float64)

    with _timed(t, "downsample"):
        down, down_index = voxel_downsample(pts, cfg.voxel_size)
    with _timed(t, "planes"):
        planes: list[tuple[np.ndarray, float]] = []
        kept = remove_dominant_planes(down, cfg, origin, planes)
    kidx = np.nonzero(kept)[0]
    kpts = down[kidx]
    if kidx.size < cfg.min_cluster_points:
        return SegmentationResult([], origin, down.astype(np.float32), down_index, kept, t)
    tree = cKDTree(kpts)
    spacing = point_spacing(kpts, tree=tree)
    given = cfg
    wide = sparse_scales(cfg.scales, cfg.don_spacings * spacing) if cfg.don_spacings > 0 else cfg.scales
    widened = wide != cfg.scales
    if widened:
        cfg = replace(cfg, scales=wide)

    with _timed(t, "normals"):
        pcd = _pcd(kpts)
        normals: dict[float, np.ndarray] = {}
        for s in cfg.scales:
            if s.radius_small not in normals:
                normals[s.radius_small] = _normals(pcd, s.radius_small, cfg.max_nn_small, origin)
            if s.radius_large not in normals:
                # large-radius normals on a coarser copy (cell = r_l / large_cells), copied to the points of each
                # cell: the same scale at ~1/10 of the neighbours (a radius search at full density is the bottleneck)
                cell = max(cfg.voxel_size, s.radius_large / cfg.large_cells)
                coarse, cmap = voxel_downsample(kpts, cell)
                normals[s.radius_large] = _normals(_pcd(coarse), s.radius_large, cfg.max_nn_large, origin)[cmap]
    with _timed(t, "don"):
        dons = [np.linalg.norm(normals[s.radius_small] - normals[s.radius_large], axis=1) / 2 for s in cfg.scales]
    completed: list[_Item] = []
    for si, (s, don) in enumerate(zip(cfg.scales, dons, strict=True)):
        ns, nl = normals[s.radius_small], normals[s.radius_large]
        with _timed(t, "clustering"):
            clusters = _euclidean_clusters(kpts, np.nonzero(don > s.don_threshold)[0], s.cluster_eps, cfg)
        with _timed(t, "completion"):
            first = [
                it
                for m in clusters
                for it in _grow(kpts, ns, nl, don, s.don_threshold, tree, m, origin, cfg, si, planes, s.cluster_eps)
            ]
        if cfg.merge_pass and first:
            # a part whose DoN response is broken into pieces (the flat top of a long handle bar) is whole again
            # once the completed pieces are clustered together; both passes are kept (over-segmentation)
            with _timed(t, "clustering"):
                union = np.unique(np.concatenate([it[1] for it in first]))
                merged = _euclidean_clusters(kpts, union, s.cluster_eps, cfg)
            with _timed(t, "completion"):
                completed += [
                    it
                    for m in merged
                    for it in _grow(kpts, ns, nl, don, s.don_threshold, tree, m, origin, cfg, si, planes, s.cluster_eps)
                ]
        completed += first
    with _timed(t, "completion"):
        completed = _deduplicate(completed, cfg.dedup_iou)
    if widened and not completed:  # the wider radii smoothed every part away: the fixed ones rather than nothing
        return generate_candidates(points, sensor_origin, replace(given, don_spacings=0.0), timings)
    if cfg.region_grow:
        with _timed(t, "region_grow"):
            eps = {si: s.cluster_eps for si, s in enumerate(cfg.scales)}
            extra = []
            for si, grown, body_n, surface in completed:
                if surface is None:
                    continue
                v = _region_grow(kpts, tree, grown, body_n, surface, eps[si], cfg)
                if (
                    v is not None
                    and cfg.min_cluster_points <= v.size <= cfg.max_cluster_points
                    and cfg.min_extent <= principal_extent(kpts[v]) <= cfg.max_extent
                ):
                    extra.append((si, v, body_n, surface))
            if cfg.nested:
                for si, grown, _, _ in completed:
                    extra += _nested(kpts, normals[cfg.scales[si].radius_small], grown, origin, eps[si], cfg, si)
            completed = _deduplicate(completed + extra, cfg.dedup_iou)
    if cfg.patch_noise_k > 0 and cfg.plane_noise_1m > 0:
        with _timed(t, "completion"):
            completed = [it for it in completed if not _noise_patch(kpts, it, origin, cfg)]
    if cfg.panels:
        with _timed(t, "panels"):
            small = normals[cfg.scales[0].radius_small]
            radius = cfg.panel.normal_spacings * spacing
            if radius > cfg.scales[0].radius_small:  # a sparse view: normals over enough neighbours to agree
                small = _normals(pcd, radius, cfg.max_nn_small, origin)  # the cloud of the normals step
            voxel_kept = np.full(len(down), -1, np.int64)
            voxel_kept[kidx] = np.arange(kidx.size)
            found = panel_items(
                kpts, small, dons[0], origin, [it[1] for it in completed], cfg.panel, np.asarray(cfg.up, np.float64),
                dense=(pts, voxel_kept[down_index]), spacing=spacing,
            )  # fmt: skip
            completed = _deduplicate(completed + [(len(cfg.scales), v, n, c) for v, n, c in found], cfg.dedup_iou)
    with _timed(t, "frames"):
        candidates = []
        for si, grown, body_n, surface in completed:
            vox_mask = np.zeros(len(down), bool)
            vox_mask[kidx[grown]] = True
            rows = np.flatnonzero(vox_mask[down_index])
            cpts = pts[rows]
            offset = None if surface is None else float(np.dot(cpts.mean(axis=0) - surface, body_n))
            frame = part_frame(cpts, body_n, origin, offset, cfg.up, cfg.user_right)
            candidates.append(Candidate(rows, cpts, frame, body_n, si, kidx[grown], panel=si == len(cfg.scales)))
    return SegmentationResult(candidates, origin, down.astype(np.float32), down_index, kept, t)


def sparse_scales(scales: tuple[ScaleParams, ...], min_radius: float) -> tuple[ScaleParams, ...]:
    """Each scale whose small radius is under ``min_radius`` scaled up (radii and clustering distance alike) so
    that it is ``min_radius``; the others as they are."""
    out = []
    for s in scales:
        f = min_radius / s.radius_small
        wider = ScaleParams(f * s.radius_small, f * s.radius_large, s.don_threshold, f * s.cluster_eps)
        out.append(s if f <= 1.0 else wider)
    return tuple(out)


def _noise_patch(kpts: np.ndarray, item: _Item, origin: np.ndarray, cfg: SegmentationConfig) -> bool:
    """True when a completed candidate's points stand, at the median, less than ``patch_noise_k`` depth-noise σ above
    its body surface: a patch of the surface itself (σ(r) = ``plane_noise_1m`` · r² at its centroid's range)."""
    _, v, n, surface = item
    if surface is None:
        return False
    p = kpts[v]
    height = float(np.median((p - surface) @ n))
    return height < cfg.patch_noise_k * float(depth_noise(p.mean(axis=0, keepdims=True), origin, cfg)[0])


def depth_noise(points: np.ndarray, origin: np.ndarray, cfg: SegmentationConfig) -> np.ndarray:
    """(n,) depth-noise σ (m) at each point: ``plane_noise_1m`` · r², r its range from the sensor ``origin``."""
    r2 = np.sum((np.asarray(points, np.float64) - np.asarray(origin, np.float64)) ** 2, axis=1)
    return cfg.plane_noise_1m * r2


def _euclidean_clusters(kpts: np.ndarray, sel: np.ndarray, eps: float, cfg: SegmentationConfig) -> list[np.ndarray]:
    """Euclidean clusters of ``kpts[sel]`` (Open3D DBSCAN with min_points=1) within the size bounds."""
    if sel.size < cfg.min_cluster_points:
        return []
    labels = np.asarray(_pcd(kpts[sel]).cluster_dbscan(eps=eps, min_points=1))
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    return [
        sel[g]
        for g in np.split(order, bounds)
        if labels[g[0]] >= 0 and cfg.min_cluster_points <= g.size <= cfg.max_cluster_points
    ]


def _grow(
    kpts: np.ndarray,
    normals_small: np.ndarray,
    normals_large: np.ndarray,
    don: np.ndarray,
    threshold: float,
    tree: cKDTree,
    members: np.ndarray,
    origin: np.ndarray,
    cfg: SegmentationConfig,
    scale: int,
    planes: list[tuple[np.ndarray, float]] = (),  # type: ignore[assignment]
    eps: float = 0.01,
) -> list[_Item]:
    """Complete a cluster and apply the hand-size bounds."""
    grown, body_n, surface = _complete(
        kpts, normals_small, normals_large, don, threshold, tree, members, origin, cfg, planes
    )
    out: list[_Item] = []
    for v in [grown]:
        if not cfg.min_cluster_points <= v.size <= cfg.max_cluster_points:
            continue
        ext = principal_extent(kpts[v])
        if cfg.min_extent <= ext <= cfg.max_extent:
            out.append((scale, v, body_n, surface))
    return out


def _nested(
    kpts: np.ndarray,
    normals_small: np.ndarray,
    grown: np.ndarray,
    origin: np.ndarray,
    eps: float,
    cfg: SegmentationConfig,
    scale: int,
) -> list[_Item]:
    """Parts standing on a raised body element (a toggle on a switch plate): the candidate's own dominant face
    taken as the body surface, and the clusters of its points standing above that face as candidates."""
    pts = kpts[grown]
    if grown.size < 3 * cfg.min_cluster_points or principal_extent(pts) < cfg.nested_min_extent:
        return []
    c = pts.mean(axis=0)
    n, face = _body_surface(normals_small, grown, origin - c)
    if face.size < 0.3 * grown.size:
        return []
    base = float(np.median((kpts[face] - c) @ n))
    raised = grown[(pts - c) @ n - base > 2 * cfg.fill_height]
    if not cfg.min_cluster_points <= raised.size <= 0.8 * grown.size:
        return []
    out: list[_Item] = []
    for sub in _euclidean_clusters(kpts, raised, eps, cfg):
        if cfg.min_extent <= principal_extent(kpts[sub]) <= cfg.max_extent:
            out.append((scale, sub, n, c + base * n))
    return out


def _region_grow(
    kpts: np.ndarray,
    tree: cKDTree,
    grown: np.ndarray,
    normal: np.ndarray,
    surface: np.ndarray,
    eps: float,
    cfg: SegmentationConfig,
) -> np.ndarray | None:
    """The completed cluster plus every point standing above the same body surface that is connected to it (within
    ``eps``, up to 5 cm beyond its radius and half a hand-size from its centroid): recovers a lever's arm or a
    dial's face lying along the body, which neither DoN nor the footprint fill reach. None when it adds (almost)
    nothing."""
    c = kpts[grown].mean(axis=0)
    r = float(np.linalg.norm(kpts[grown] - c, axis=1).max())
    near = np.asarray(tree.query_ball_point(c, min(cfg.max_extent / 2, r + 0.05)), dtype=np.int64)
    raised = near[(kpts[near] - surface) @ normal > cfg.fill_height]
    cand = np.union1d(grown, raised)
    if cand.size <= grown.size * 1.1:
        return None
    pairs = cKDTree(kpts[cand]).query_pairs(eps, output_type="ndarray")
    graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(cand.size, cand.size))
    _, comp = connected_components(graph, directed=False)
    keep = np.isin(comp, np.unique(comp[np.searchsorted(cand, grown)]))
    out = cand[keep]
    return out if out.size > grown.size * 1.1 else None


def _complete(
    kpts: np.ndarray,
    normals_small: np.ndarray,
    normals_large: np.ndarray,
    don: np.ndarray,
    threshold: float,
    tree: cKDTree,
    members: np.ndarray,
    origin: np.ndarray,
    cfg: SegmentationConfig,
    planes: list[tuple[np.ndarray, float]] = (),  # type: ignore[assignment]
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Grow a DoN cluster by the points in its footprint that stand above the surrounding body surface.

    Returns the grown member indices, the unit body normal (towards the sensor) and a point on the body surface.
    """
    cpts = kpts[members]
    c = cpts.mean(axis=0)
    radius = float(np.linalg.norm(cpts - c, axis=1).max())
    near = np.asarray(tree.query_ball_point(c, radius + cfg.fill_margin), dtype=np.int64)
    is_member = np.zeros(len(kpts), bool)
    is_member[members] = True
    wall = None
    for pn, pd in planes:  # a part right on a removed wall (a wall-mounted switch): that wall is its body surface
        if 0.0 <= float(pn @ c + pd) < 0.5 * radius + 0.01:
            wall = (pn, -float(pn @ c + pd))
            break
    ring = near[~is_member[near] & (don[near] <= threshold)]
    if wall is not None:
        n, base = wall
    elif ring.size >= 5:
        n, ring = _body_surface(normals_small, near[~is_member[near]], origin - c)
        base = float(np.median((kpts[ring] - c) @ n))
    else:
        n = normals_large[members].mean(axis=0)
        if float(np.linalg.norm(n)) < 1e-9:
            n = origin - c
        n = n / np.linalg.norm(n)
        return np.sort(members), (n if np.dot(n, origin - c) >= 0 else -n), None
    if not cfg.fill:
        return np.sort(members), n, c + base * n
    # footprint: within the members' in-plane radius (+1 voxel) around the centroid
    rel = kpts[near] - c
    height = rel @ n - base
    inplane = rel - np.outer(rel @ n, n)
    member_inplane = (cpts - c) - np.outer((cpts - c) @ n, n)
    r_in = float(np.linalg.norm(member_inplane, axis=1).max()) + cfg.voxel_size
    add = near[(height > cfg.fill_height) & (np.linalg.norm(inplane, axis=1) <= r_in)]
    grown = np.union1d(members, add)
    if wall is None:
        # the body surface once more, from the ring around the completed part (its own flat faces are now in)
        is_member[grown] = True
        ring2 = near[~is_member[near] & (don[near] <= threshold)]
        if ring2.size >= 5:
            n, ring2 = _body_surface(normals_small, near[~is_member[near]], origin - c)
            base = float(np.median((kpts[ring2] - c) @ n))
    return grown, n, c + base * n


def _body_surface(normals: np.ndarray, ring: np.ndarray, to_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The dominant normal among ``normals[ring]`` (the one with most normals within 20°; a mean would be pulled
    by the part's own faces or a neighbouring face) and the ring points that share it."""
    nr = normals[ring]
    seeds = nr[:: max(1, len(nr) // 48)]
    votes = (nr @ seeds.T > _COS_20).sum(axis=0)
    inl = nr @ seeds[int(np.argmax(votes))] > _COS_20
    n = nr[inl].mean(axis=0)
    n = n / max(float(np.linalg.norm(n)), 1e-12)
    if float(np.dot(n, to_sensor)) < 0:
        n = -n
    return n, ring[inl]


def _deduplicate(items: list[_Item], iou_threshold: float) -> list[_Item]:
    """Drop candidates whose IoU with an earlier (kept) one is ≥ ``iou_threshold``."""
    if len(items) < 2:
        return items
    rows = np.concatenate([np.full(it[1].size, k) for k, it in enumerate(items)])
    cols = np.concatenate([it[1] for it in items])
    A = sparse.csr_matrix((np.ones(rows.size, np.float32), (rows, cols)), shape=(len(items), int(cols.max()) + 1))
    inter = (A @ A.T).toarray()
    size = np.diag(inter)
    iou = inter / np.maximum(size[:, None] + size[None, :] - inter, 1)
    kept: list[int] = []
    for k in range(len(items)):
        if not kept or iou[k, kept].max() < iou_threshold:
            kept.append(k)
    return [items[k] for k in kept]


def candidate_iou(rows: np.ndarray, truth_mask: np.ndarray) -> float:
    """IoU of a candidate's input rows with a boolean ground-truth mask over the input cloud."""
    inter = int(np.count_nonzero(truth_mask[rows]))
    union = rows.size + int(np.count_nonzero(truth_mask)) - inter
    return inter / union if union else 0.0
