"""A simulated single-view depth camera: one ray per pixel against labelled triangle meshes, with sensor artefacts.

Visibility comes from ray casting (Open3D ``o3d.t.geometry.RaycastingScene``, Embree): the first hit of each
pixel's ray gives its point and the label of the mesh it hit, so self-occlusion, occlusion between parts and
the shadow behind an object come out as a real sensor sees them. The artefacts follow
``docs/real-scenes.md`` and are all drawn from one seeded generator:

- depth noise along the ray, sigma = ``noise_sigma_1m`` * z^2 (z in metres), plus sub-mm isotropic jitter;
- lost returns at grazing incidence: every hit with |cos| < ``grazing_cos_min``, and a share falling linearly from
  ``grazing_drop_max`` to 0 between that and ``grazing_cos_partial``;
- speckle drop-out, a few small irregular holes (blobs of a given size in metres), per-mesh drop-out (glass);
- mixed ("flying") pixels: a fraction of the pixels at depth discontinuities put between the two surfaces.

Example::

    from dme.sensing import DepthCameraConfig, LabelledMesh, SensorPose, render_depth_view
    view = render_depth_view([LabelledMesh(v, f, label=1)], SensorPose((0, -1, 0.5), (0, 0, 0)), seed=0)
    view.points, view.labels, view.sensor_origin

Run its tests with ``python -m pytest tests/sensing -q``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import open3d as o3d


@dataclass(frozen=True)
class DepthCameraConfig:
    """Intrinsics (a RealSense D435-like pinhole by default) and the artefact model; lengths in metres."""

    width: int = 848
    height: int = 480
    hfov_deg: float = 87.0
    vfov_deg: float = 58.0
    min_range: float = 0.1
    max_range: float = 4.0
    noise_sigma_1m: float = 0.0025  # depth noise at z = 1 m, grows with z^2
    jitter_sigma: float = 0.0003  # isotropic, per point
    grazing_cos_min: float = 0.07  # every return below this |cos| is lost
    grazing_cos_partial: float = 0.25  # between the two a share of returns is lost ...
    grazing_drop_max: float = 0.6  # ... falling linearly from this share (at grazing_cos_min) to 0
    speckle_dropout: float = 0.01
    n_holes: tuple[int, int] = (2, 6)  # a few irregular holes per view, drawn uniformly in this range
    hole_size_m: tuple[float, float] = (0.01, 0.03)  # blob diameter
    edge_jump_m: float = 0.02  # a depth jump larger than this between neighbours is a discontinuity
    mixed_pixel_fraction: float = 0.3  # share of the edge pixels placed between the two surfaces

    def __post_init__(self) -> None:
        if self.width < 2 or self.height < 2:
            raise ValueError(f"DepthCameraConfig: image {self.width}x{self.height} is too small")
        if not (0 < self.hfov_deg < 180 and 0 < self.vfov_deg < 180):
            raise ValueError(f"DepthCameraConfig: fields of view {self.hfov_deg}, {self.vfov_deg} not in (0, 180)")
        if not 0 <= self.min_range < self.max_range:
            raise ValueError(
                f"DepthCameraConfig: need 0 <= min_range < max_range, got {self.min_range}, {self.max_range}"
            )
        for name in ("grazing_drop_max", "speckle_dropout", "mixed_pixel_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"DepthCameraConfig: {name} = {getattr(self, name)} is not a share in [0, 1]")
        if not 0.0 <= self.grazing_cos_min <= self.grazing_cos_partial <= 1.0:
            raise ValueError("DepthCameraConfig: need 0 <= grazing_cos_min <= grazing_cos_partial <= 1")

    @property
    def fx(self) -> float:
        return 0.5 * self.width / np.tan(np.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        return 0.5 * self.height / np.tan(np.radians(self.vfov_deg) / 2)

    def intrinsics(self) -> dict[str, float]:
        """Pinhole intrinsics (pixel centres at integer + 0.5), for the record next to a view."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.width / 2,
            "cy": self.height / 2,
            "hfov_deg": self.hfov_deg,
            "vfov_deg": self.vfov_deg,
        }

    @classmethod
    def ideal(cls, **overrides: object) -> DepthCameraConfig:
        """The same camera with every artefact off (exact first hits), for tests and ground truth."""
        clean: dict[str, object] = {
            "noise_sigma_1m": 0.0,
            "jitter_sigma": 0.0,
            "grazing_cos_min": 0.0,
            "grazing_cos_partial": 0.0,
            "grazing_drop_max": 0.0,
            "speckle_dropout": 0.0,
            "n_holes": (0, 0),
            "mixed_pixel_fraction": 0.0,
        }
        clean.update(overrides)
        return cls(**clean)  # type: ignore[arg-type]


@dataclass(frozen=True)
class LabelledMesh:
    """A triangle mesh in the world frame; ``label`` goes to every point on it, ``dropout`` is its share of lost
    returns (glass, shiny metal)."""

    vertices: np.ndarray  # (V,3)
    triangles: np.ndarray  # (T,3) int
    label: int
    dropout: float = 0.0

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices)
        t = np.asarray(self.triangles)
        if v.ndim != 2 or v.shape[1] != 3 or t.ndim != 2 or t.shape[1] != 3:
            raise ValueError(f"LabelledMesh: vertices {v.shape} and triangles {t.shape} must both be (n, 3)")
        if len(t) and (t.min() < 0 or t.max() >= len(v)):
            raise ValueError(f"LabelledMesh: triangle indices outside [0, {len(v)})")
        if not np.isfinite(v).all():
            raise ValueError("LabelledMesh: vertices contain NaN or inf")
        if not 0.0 <= self.dropout <= 1.0:
            raise ValueError(f"LabelledMesh: dropout {self.dropout} is not a share in [0, 1]")


@dataclass(frozen=True)
class SensorPose:
    """Where the sensor is and what it looks at (world frame); ``up`` fixes the roll."""

    origin: tuple[float, float, float] | np.ndarray
    look_at: tuple[float, float, float] | np.ndarray
    up: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 1.0)

    def rotation(self) -> np.ndarray:
        """Columns: the camera's x (right), y (down) and z (forward) axes in the world frame."""
        o = np.asarray(self.origin, np.float64)
        forward = np.asarray(self.look_at, np.float64) - o
        n = np.linalg.norm(forward)
        if n < 1e-9:
            raise ValueError("SensorPose: look_at coincides with origin")
        forward /= n
        right = np.cross(forward, np.asarray(self.up, np.float64))
        if np.linalg.norm(right) < 1e-6:
            raise ValueError("SensorPose: up is parallel to the viewing direction")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        return np.stack([right, down, forward], axis=1)


@dataclass
class DepthView:
    """The returns of one view: world-frame points, their labels, and the pixel each came from."""

    points: np.ndarray  # (N,3) float32, world frame
    labels: np.ndarray  # (N,) int32
    pixels: np.ndarray  # (N,2) int32: row, column
    sensor_origin: np.ndarray  # (3,) float64
    image_size: tuple[int, int]  # height, width

    def crop(self, lo: Sequence[float] | np.ndarray, hi: Sequence[float] | np.ndarray) -> DepthView:
        """Only the points inside the axis-aligned box [lo, hi]."""
        lo_a, hi_a = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        keep = np.all((self.points >= lo_a) & (self.points <= hi_a), axis=1)
        return DepthView(self.points[keep], self.labels[keep], self.pixels[keep], self.sensor_origin, self.image_size)


def _pixel_rays(config: DepthCameraConfig, pose: SensorPose) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions (H*W,3) in the world frame, row-major, and their camera-frame z components."""
    u = (np.arange(config.width) + 0.5 - config.width / 2) / config.fx
    v = (np.arange(config.height) + 0.5 - config.height / 2) / config.fy
    uu, vv = np.meshgrid(u, v)
    cam = np.stack([uu, vv, np.ones_like(uu)], axis=-1).reshape(-1, 3)
    cam /= np.linalg.norm(cam, axis=1, keepdims=True)
    return cam @ pose.rotation().T, cam[:, 2].copy()


def _holes(rng: np.random.Generator, depth: np.ndarray, valid: np.ndarray, config: DepthCameraConfig) -> np.ndarray:
    """A mask of a few irregular blobs (unions of 3 discs) centred on valid pixels, sized in metres at their depth."""
    h, w = depth.shape
    mask = np.zeros((h, w), bool)
    n = int(rng.integers(config.n_holes[0], config.n_holes[1] + 1)) if config.n_holes[1] > 0 else 0
    idx = np.flatnonzero(valid)
    if n == 0 or len(idx) == 0:
        return mask
    rows, cols = np.mgrid[0:h, 0:w]
    for c in rng.choice(idx, size=n):
        r0, c0 = divmod(int(c), w)
        radius_px = 0.5 * rng.uniform(*config.hole_size_m) * config.fx / max(depth[r0, c0], 1e-3)
        for _ in range(3):
            dr, dc = rng.normal(0.0, 0.35 * radius_px, size=2)
            rr = radius_px * rng.uniform(0.5, 0.8)
            mask |= (rows - r0 - dr) ** 2 + (cols - c0 - dc) ** 2 <= rr**2
    return mask


def render_depth_view(
    meshes: Sequence[LabelledMesh],
    pose: SensorPose,
    config: DepthCameraConfig | None = None,
    seed: int = 0,
) -> DepthView:
    """Cast one ray per pixel from ``pose`` against ``meshes``; the first hits, with the artefacts of ``config``.

    Returns the surviving returns as world-frame points with the label of the mesh each hit. Deterministic in
    ``seed``.
    """
    config = config or DepthCameraConfig()
    if not meshes:
        raise ValueError("render_depth_view: no meshes to see")
    scene = o3d.t.geometry.RaycastingScene()
    geometry_to_mesh: dict[int, int] = {}
    for i, m in enumerate(meshes):
        if len(m.triangles) == 0:
            continue
        gid = scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(m.vertices, np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(m.triangles, np.uint32)),
        )
        geometry_to_mesh[int(gid)] = i
    if not geometry_to_mesh:
        raise ValueError("render_depth_view: the meshes have no triangles")
    origin = np.asarray(pose.origin, np.float64)
    dirs, z_per_t = _pixel_rays(config, pose)
    rays = np.concatenate([np.broadcast_to(origin, dirs.shape), dirs], axis=1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().astype(np.float64)
    gids = hit["geometry_ids"].numpy().astype(np.int64)
    normals = hit["primitive_normals"].numpy().astype(np.float64)

    h, w = config.height, config.width
    z = t * z_per_t
    valid = np.isfinite(t) & (z >= config.min_range) & (z <= config.max_range)
    mesh_index = np.full(len(t), -1, np.int64)
    lookup = np.full(max(geometry_to_mesh) + 1, -1, np.int64)
    lookup[list(geometry_to_mesh)] = list(geometry_to_mesh.values())
    mesh_index[valid] = lookup[gids[valid]]
    labels = np.zeros(len(t), np.int32)
    labels[valid] = np.array([m.label for m in meshes], np.int32)[mesh_index[valid]]

    rng = np.random.default_rng(seed)
    # mixed pixels, found on the clean depth image: a pixel whose 4-neighbour is a jump away in depth
    depth_img = np.where(valid, z, np.inf).reshape(h, w)
    new_z = z.copy()
    if config.mixed_pixel_fraction > 0:
        finite = np.isfinite(depth_img)
        best_jump = np.zeros((h, w))
        other = np.zeros((h, w))
        for axis, shift in ((0, 1), (0, -1), (1, 1), (1, -1)):
            nb = np.roll(depth_img, shift, axis=axis)
            nb_ok = np.roll(finite, shift, axis=axis)
            edge_row = 0 if shift == 1 else -1
            nb_ok = nb_ok.copy()
            if axis == 0:
                nb_ok[edge_row, :] = False
            else:
                nb_ok[:, edge_row] = False
            with np.errstate(invalid="ignore"):  # inf - inf where neither pixel has a return
                jump = np.where(finite & nb_ok, np.abs(nb - depth_img), 0.0)
            better = jump > best_jump
            best_jump = np.where(better, jump, best_jump)
            other = np.where(better, nb, other)
        edge = (best_jump > config.edge_jump_m).reshape(-1)
        chosen = edge & (rng.random(len(z)) < config.mixed_pixel_fraction)
        s = rng.uniform(0.1, 0.9, size=int(chosen.sum()))
        new_z[chosen] = (1 - s) * z[chosen] + s * other.reshape(-1)[chosen]

    # depth noise along the ray (sigma grows with z^2)
    if config.noise_sigma_1m > 0:
        new_z = new_z + rng.normal(0.0, 1.0, len(z)) * config.noise_sigma_1m * np.where(valid, z, 0.0) ** 2

    keep = valid.copy()
    # grazing incidence
    cos = np.abs(np.einsum("ij,ij->i", np.nan_to_num(normals), dirs))
    if config.grazing_cos_partial > 0:
        span = max(config.grazing_cos_partial - config.grazing_cos_min, 1e-9)
        p_drop = np.clip((config.grazing_cos_partial - cos) / span, 0.0, 1.0) * config.grazing_drop_max
        p_drop[cos < config.grazing_cos_min] = 1.0
        keep &= rng.random(len(z)) >= p_drop
    # per-mesh drop-out (glass) and speckle
    mesh_drop = np.array([m.dropout for m in meshes] + [0.0])[mesh_index]
    keep &= rng.random(len(z)) >= np.maximum(mesh_drop, config.speckle_dropout)
    # holes
    keep &= ~_holes(rng, depth_img, valid.reshape(h, w), config).reshape(-1)

    idx = np.flatnonzero(keep)
    t_new = new_z[idx] / z_per_t[idx]
    pts = origin + dirs[idx] * t_new[:, None]
    if config.jitter_sigma > 0:
        pts = pts + rng.normal(0.0, config.jitter_sigma, pts.shape)
    pixels = np.stack(np.divmod(idx, w), axis=1).astype(np.int32)
    return DepthView(pts.astype(np.float32), labels[idx], pixels, origin.copy(), (h, w))
