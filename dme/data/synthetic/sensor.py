"""A simulated Kinect-like depth view of an appliance: analytic ray casting plus sensor artefacts.

One ray per pixel of a pinhole camera looking at the appliance from ``distance`` m at an elevation and an
azimuth; the nearest surface along each ray is kept (so the cloud is one depth view, with self-occlusion).
Artefacts: depth noise along the ray, σ = ``noise_coeff``·z² m (z = depth along the optical axis); disparity
quantisation (Kinect v1: Δz ≈ 2.85e-3·z² m); dropout at grazing incidence, a few missing patches and random
isolated misses. The returned cloud is subsampled to exactly ``n_points`` (when more were seen).

Optional artefacts, all off by default (the Table-I ``synthetic`` view): a hard grazing floor (every return
below ``grazing_floor`` lost), mixed ("flying") pixels at depth discontinuities, sub-mm isotropic jitter, a
camera field of view clipping the image window, a crop to the workspace box and glass that returns few rays
(``render(..., glass=...)``). :data:`REALSENSE` switches them on for a RealSense-D435-like view
(``/work/shared/docs/real-scenes.md``).

    python -c "from dme.data.synthetic.sensor import SensorConfig; print(SensorConfig())"
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dme.data.synthetic.geometry import Primitive, corners, raycast

FOCAL_BASELINE = 43.5  # f (px) · baseline (m) of a Kinect v1: 580 px × 0.075 m
SUBPIXEL = 8.0  # disparity resolution 1/8 px


@dataclass(frozen=True)
class SensorConfig:
    distance: tuple[float, float] = (0.8, 1.5)  # m, sensor to appliance centre
    elevation_deg: tuple[float, float] = (5.0, 40.0)
    azimuth_deg: tuple[float, float] = (-35.0, 35.0)
    noise_coeff: float = 1.5e-3  # σ = noise_coeff · z²  (m)
    quantize: bool = True
    grazing_cos: float = 0.2  # rays hitting a surface at |cos| below this may drop out
    holes: tuple[int, int] = (0, 4)  # number of missing patches
    hole_radius: tuple[float, float] = (0.02, 0.06)  # fraction of the image diagonal
    isolated_dropout: float = 0.01
    margin: float = 0.05  # m of context around the appliance's bounding box
    grazing_floor: float = 0.0  # rays at |cos| below this always drop out (0: only the linear ramp)
    mixed_pixels: float = 0.0  # share of foreground edge pixels placed between the two surfaces
    edge_jump: float = 0.02  # m: a depth step between neighbouring pixels above this is a discontinuity
    jitter: float = 0.0  # m: isotropic noise added to every point
    fov_deg: tuple[float, float] | None = None  # (horizontal, vertical): clip the image window to the camera
    crop: bool = False  # keep only points inside the focus box grown by ``margin`` (the workspace box)
    keep_frac: float = 0.8  # expected share of hits surviving the dropouts (sizes the ray grid)
    glass_return: float = 0.1  # probability that a ray hitting glass returns from it


# RealSense-D435-like (HFOV 87°, VFOV 58°, 0.6–1.2 m, noise σ 2.5 mm at 1 m ∝ z², grazing returns lost below
# |cos| 0.07 and mostly up to 0.25, 1 % speckle, a few 1–3 cm holes, flying pixels, a 15 cm workspace crop)
REALSENSE = SensorConfig(
    distance=(0.6, 1.2),
    noise_coeff=2.5e-3,
    quantize=False,
    grazing_cos=0.25,
    grazing_floor=0.07,
    holes=(1, 4),
    hole_radius=(0.006, 0.02),
    isolated_dropout=0.01,
    margin=0.15,
    mixed_pixels=0.35,
    jitter=4e-4,
    fov_deg=(87.0, 58.0),
    crop=True,
    keep_frac=0.85,
)


@dataclass
class View:
    points: np.ndarray  # (n,3) float64, scene frame
    labels: np.ndarray  # (n,) int32
    origin: np.ndarray  # (3,)


def sensor_pose(
    rng: np.random.Generator, center: np.ndarray, cfg: SensorConfig, min_elev: float = 0.0, az_bias: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Sensor origin and camera rotation (columns: image right, image down, optical axis) looking at ``center``."""
    dist = rng.uniform(*cfg.distance)
    elev = np.radians(rng.uniform(max(cfg.elevation_deg[0], min_elev), max(cfg.elevation_deg[1], min_elev + 5)))
    lo, hi = cfg.azimuth_deg
    az = np.radians(np.clip(rng.uniform(lo, hi) + az_bias, -60, 60))
    # the user stands at -y; azimuth turns towards +x
    offset = np.array([np.sin(az) * np.cos(elev), -np.cos(az) * np.cos(elev), np.sin(elev)]) * dist
    origin = center + offset
    fwd = (center - origin) / dist
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    return origin, np.stack([right, down, fwd], axis=1)


def _rays(R: np.ndarray, lo: np.ndarray, hi: np.ndarray, n_rays: int) -> tuple[np.ndarray, np.ndarray, int, int]:
    w_img, h_img = hi - lo
    f = np.sqrt(n_rays / max(w_img * h_img, 1e-9))
    W, H = max(int(np.ceil(w_img * f)), 2), max(int(np.ceil(h_img * f)), 2)
    u = lo[0] + (np.arange(W) + 0.5) / f
    v = lo[1] + (np.arange(H) + 0.5) / f
    uu, vv = np.meshgrid(u, v)
    d_cam = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)
    d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
    pix = np.stack(np.meshgrid(np.arange(W), np.arange(H)), axis=-1).reshape(-1, 2)
    return d_cam @ R.T, pix, W, H


def render(
    rng: np.random.Generator,
    prims: list[Primitive],
    focus: list[Primitive],
    origin: np.ndarray,
    R: np.ndarray,
    n_points: int,
    cfg: SensorConfig,
    protect: int = 0,
    glass: list[Primitive] | None = None,
) -> View:
    """Ray-cast ``prims`` from ``origin``; the image window frames the ``focus`` primitives plus a margin.

    ``protect``: number of part labels (0..protect-1) that a missing patch may not wipe out (> half their points).
    ``glass``: primitives (with their labels) that return a ray with probability ``cfg.glass_return`` and let it
    pass otherwise.
    """
    pts = np.concatenate([corners(p) for p in focus])
    lo3, hi3 = pts.min(0) - cfg.margin, pts.max(0) + cfg.margin
    box8 = np.array([[a, b, c] for a in (lo3[0], hi3[0]) for b in (lo3[1], hi3[1]) for c in (lo3[2], hi3[2])])
    cam = (box8 - origin) @ R
    uv = cam[:, :2] / cam[:, 2:3]
    lo, hi = uv.min(0), uv.max(0)
    if cfg.fov_deg is not None:
        half = np.tan(np.radians(np.asarray(cfg.fov_deg)) / 2)
        lo, hi = np.maximum(lo, -half), np.minimum(hi, half)

    def inside(t: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        ok = np.isfinite(t)
        if cfg.crop:
            p = origin + dirs * np.where(ok, t, 0.0)[:, None]
            ok &= np.all((p >= lo3) & (p <= hi3), axis=1)
        return ok

    # pilot pass for the hit fraction, then the full pass
    dirs, _, _, _ = _rays(R, lo, hi, 3000)
    t, _, _ = raycast(origin, dirs, prims)
    frac = max(float(np.mean(inside(t, dirs) if cfg.crop else np.isfinite(t))), 0.05)
    keep_frac = cfg.keep_frac
    dirs, pix, W, H = _rays(R, lo, hi, int(n_points / (frac * keep_frac)) + 64)
    t, lab, nrm = raycast(origin, dirs, prims)
    if glass:
        tg, lg, ng = raycast(origin, dirs, glass)
        back = (tg < t) & (rng.random(len(t)) < cfg.glass_return)
        t, lab, nrm = np.where(back, tg, t), np.where(back, lg, lab), np.where(back[:, None], ng, nrm)
    hit = inside(t, dirs) if cfg.crop else np.isfinite(t)
    if cfg.mixed_pixels > 0:
        depth = np.full((H, W), np.inf)
        depth[pix[hit, 1], pix[hit, 0]] = t[hit]
    dirs, pix, t, lab, nrm = dirs[hit], pix[hit], t[hit], lab[hit], nrm[hit]
    keep = np.ones(len(t), bool)
    # grazing-angle dropout
    cosi = np.abs(np.sum(nrm * dirs, axis=1))
    if cfg.grazing_floor > 0:
        ramp = (cfg.grazing_cos - cosi) / (cfg.grazing_cos - cfg.grazing_floor)
        p_drop = np.where(cosi < cfg.grazing_floor, 1.0, np.clip(ramp, 0, 1))
    else:
        p_drop = np.clip((cfg.grazing_cos - cosi) / cfg.grazing_cos, 0, 1)
    keep &= rng.random(len(t)) >= p_drop
    keep &= rng.random(len(t)) >= cfg.isolated_dropout
    # missing patches (never most of a part)
    diag = np.hypot(W, H)
    for _ in range(int(rng.integers(cfg.holes[0], cfg.holes[1] + 1))):
        c = rng.uniform([0, 0], [W, H])
        r = rng.uniform(*cfg.hole_radius) * diag
        ax = rng.uniform(0.5, 1.5)
        inside = ((pix[:, 0] - c[0]) / (r * ax)) ** 2 + ((pix[:, 1] - c[1]) * ax / r) ** 2 < 1
        ok = True
        for k in range(protect):
            mk = lab == k
            if np.sum(mk & inside & keep) > 0.5 * np.sum(mk & keep):
                ok = False
                break
        if ok:
            keep &= ~inside
    if cfg.mixed_pixels > 0:  # flying pixels: a foreground edge pixel lands between it and the surface behind
        far = np.zeros(len(t))
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            x, y = np.clip(pix[:, 0] + dx, 0, W - 1), np.clip(pix[:, 1] + dy, 0, H - 1)
            nb = depth[y, x]
            step = np.where(np.isfinite(nb) & (nb - t > cfg.edge_jump), nb - t, 0.0)
            far = np.maximum(far, step)
        edge = (far > 0) & (rng.random(len(t)) < cfg.mixed_pixels)
        t = t + np.where(edge, rng.random(len(t)) * far, 0.0)
    dirs, t, lab = dirs[keep], t[keep], lab[keep]
    # depth noise and disparity quantisation along the ray
    cos_axis = dirs @ R[:, 2]
    z = t * cos_axis
    z_noisy = z + rng.normal(0.0, 1.0, len(z)) * cfg.noise_coeff * z * z
    if cfg.quantize:
        disp = np.round(FOCAL_BASELINE * SUBPIXEL / z_noisy) / SUBPIXEL
        z_noisy = FOCAL_BASELINE / disp
    t_noisy = z_noisy / cos_axis
    points = origin + dirs * t_noisy[:, None]
    if cfg.jitter > 0:
        points = points + rng.normal(0.0, cfg.jitter, points.shape)
    if len(points) > n_points:
        idx = np.sort(rng.choice(len(points), n_points, replace=False))
        points, lab = points[idx], lab[idx]
    return View(points, lab.astype(np.int32), origin)
