"""Pose refinement of a retrieved demonstration: register the library part to the observed part (Open3D ICP).

    from dme.geometry.registration import RegistrationConfig, refine_part_frame
    reg = refine_part_frame(library_part_points, points[cand.indices], cand.frame, RegistrationConfig())
    reg.transform, reg.fitness, reg.rmse, reg.refined    # T_scene_part (4×4), fit score, whether ICP moved it

The retrieved trajectory is stored in the part frame of the library part it was demonstrated on; the candidate's
frame (:mod:`dme.segmentation.frames`) maps that frame into the scene from one noisy view. Refinement aligns the
library part's points (part frame) with the observed segment (scene frame), starting from the candidate's frame:

* the observed segment is the ICP *source* and the library part the *target* (both are single partial views, the
  observed one usually the smaller): ``fitness`` is then the fraction of observed points within
  ``max_correspondence`` of the library part, ``rmse`` the RMS distance of those inliers (metres);
* point-to-plane ICP (target normals estimated from the library points) after a voxel down-sampling of both;
* the start is kept (``refined`` False, ``transform`` = the candidate's frame) when the fit is no better than the
  start's (fitness down by more than ``fitness_tolerance``, or not up while the RMSE is not down), or when ICP
  moved the frame further than ``max_translation`` / ``max_rotation_deg`` (a flat face lets point-to-plane ICP
  slide along it; a different object's part can pull the frame away from the handle);
* :func:`evaluate_part_frame` scores a frame without refining it (``method`` "none").

Run the tests: ``pytest tests/geometry/test_registration.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import open3d as o3d

reg = o3d.pipelines.registration


@dataclass(frozen=True)
class RegistrationConfig:
    """ICP settings (metres, degrees)."""

    voxel: float = 0.005  # down-sampling of both clouds; 0 = none
    max_correspondence: float = 0.02  # inlier distance for ICP and for the fit score
    iterations: int = 30
    normal_radius: float = 0.015  # radius of the target's normal estimate (point-to-plane)
    # point_to_plane / point_to_point: Open3D ICP (6 DoF); translation: point-to-plane with the rotation held at the
    # start's (the candidate frame's axes come from the body normal and the horizontal; its origin is the weak part)
    estimation: Literal["point_to_plane", "point_to_point", "translation"] = "point_to_plane"
    max_translation: float = 0.05  # a refinement moving the part origin further is refused
    max_rotation_deg: float = 30.0  # a refinement turning the frame further is refused
    min_points: int = 10  # fewer points in either cloud (after down-sampling): no refinement
    # the fit is "no better" (start kept) when the fitness falls by more than this, or does not rise while the
    # inlier RMSE does not fall (ICP trades a few far inliers for a tighter fit)
    fitness_tolerance: float = 0.02

    def __post_init__(self) -> None:
        for name in ("max_correspondence", "normal_radius", "max_translation", "max_rotation_deg"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"RegistrationConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.voxel < 0:
            raise ValueError(f"RegistrationConfig.voxel must be >= 0, got {self.voxel!r}")
        if self.iterations < 1 or self.min_points < 3:
            raise ValueError("RegistrationConfig: iterations must be >= 1 and min_points >= 3")
        if self.estimation not in ("point_to_plane", "point_to_point", "translation"):
            raise ValueError(
                f"RegistrationConfig.estimation: {self.estimation!r} is not point_to_plane|point_to_point|translation"
            )


@dataclass(frozen=True)
class Registration:
    """The frame to map the library part's trajectory with, and how well the library part fits there."""

    transform: np.ndarray  # (4, 4) T_scene_part: the refined frame, or the start when not refined
    fitness: float  # fraction of observed points with a library point within max_correspondence, at ``transform``
    rmse: float  # RMS distance of those inliers (m), at ``transform``
    refined: bool  # False: the start was kept (see ``reason``)
    initial_fitness: float
    initial_rmse: float
    method: str = "icp"
    reason: str = ""  # why the start was kept ("" when refined)
    elapsed_ms: float = 0.0
    extras: dict[str, float] = field(default_factory=dict)  # translation (m) and rotation (deg) of the ICP step


def _cloud(points: np.ndarray, voxel: float) -> o3d.geometry.PointCloud:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    return pc.voxel_down_sample(voxel) if voxel > 0 else pc


def _points(name: str, points: np.ndarray) -> np.ndarray:
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected an (n, 3) point array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: points must be finite")
    return arr


def _frame(init: np.ndarray) -> np.ndarray:
    T = np.asarray(init, np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"initial frame: expected a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise ValueError("initial frame: the rotation block is not a rotation")
    return T


def _translation_icp(
    source: o3d.geometry.PointCloud, target: o3d.geometry.PointCloud, init: np.ndarray, cfg: RegistrationConfig
) -> np.ndarray:
    """Point-to-plane ICP over the translation only (rotation fixed at ``init``'s): per iteration the nearest
    target point within ``max_correspondence`` (Open3D's KD-tree) and the 3×3 normal equations of
    Σ ((p + t − q)·n)², a small ridge keeping unconstrained directions (a flat face's in-plane ones) at rest."""
    tree = o3d.geometry.KDTreeFlann(target)
    tgt = np.asarray(target.points)
    nrm = np.asarray(target.normals)
    src = np.asarray(source.points) @ init[:3, :3].T + init[:3, 3]
    t = np.zeros(3)
    for _ in range(cfg.iterations):
        p = src + t
        pairs = [(i, tree.search_hybrid_vector_3d(x, cfg.max_correspondence, 1)) for i, x in enumerate(p)]
        hit = [(i, r[1][0]) for i, r in pairs if r[0] > 0]
        if len(hit) < cfg.min_points:
            break
        si, ti = np.array(hit).T
        n = nrm[ti]
        resid = np.einsum("ij,ij->i", p[si] - tgt[ti], n)
        step = np.linalg.solve(n.T @ n + 1e-4 * len(si) * np.eye(3), -n.T @ resid)
        t += step
        if np.linalg.norm(step) < 1e-5:
            break
    out = init.copy()
    out[:3, 3] += t
    return out


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4×4 transform."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def evaluate_part_frame(
    library_points: np.ndarray,
    observed_points: np.ndarray,
    frame: np.ndarray,
    config: RegistrationConfig | None = None,
) -> Registration:
    """The fit score of ``frame`` as it is (no ICP): ``method`` "none", ``refined`` False."""
    cfg = config or RegistrationConfig()
    t0 = time.perf_counter()
    T = _frame(frame)
    target = _cloud(_points("library part points", library_points), cfg.voxel)
    source = _cloud(_points("observed part points", observed_points), cfg.voxel)
    f = r = 0.0
    if len(target.points) and len(source.points):
        ev = reg.evaluate_registration(source, target, cfg.max_correspondence, rigid_inverse(T))
        f, r = float(ev.fitness), float(ev.inlier_rmse)
    ms = (time.perf_counter() - t0) * 1e3
    return Registration(T, f, r, False, f, r, method="none", reason="not refined", elapsed_ms=ms)


def refine_part_frame(
    library_points: np.ndarray,
    observed_points: np.ndarray,
    init_frame: np.ndarray,
    config: RegistrationConfig | None = None,
) -> Registration:
    """Refine ``init_frame`` (T_scene_part, the candidate's frame) so that the library part's points
    (``library_points``, its part frame) land on ``observed_points`` (scene frame); see the module docstring."""
    cfg = config or RegistrationConfig()
    t0 = time.perf_counter()
    lib = _points("library part points", library_points)
    obs = _points("observed part points", observed_points)
    T0 = _frame(init_frame)
    target = _cloud(lib, cfg.voxel)  # part frame
    source = _cloud(obs, cfg.voxel)  # scene frame
    init = rigid_inverse(T0)  # scene → part
    if len(target.points) < cfg.min_points or len(source.points) < cfg.min_points:
        ev = (
            reg.evaluate_registration(source, target, cfg.max_correspondence, init)
            if len(target.points) and len(source.points)
            else None
        )
        f0, r0 = (float(ev.fitness), float(ev.inlier_rmse)) if ev is not None else (0.0, 0.0)
        return Registration(
            T0, f0, r0, False, f0, r0, reason="too few points", elapsed_ms=(time.perf_counter() - t0) * 1e3
        )
    if cfg.estimation in ("point_to_plane", "translation"):
        target.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius, max_nn=30))
        estimation = reg.TransformationEstimationPointToPlane()
    else:
        estimation = reg.TransformationEstimationPointToPoint()
    start = reg.evaluate_registration(source, target, cfg.max_correspondence, init)
    f0, r0 = float(start.fitness), float(start.inlier_rmse)
    if cfg.estimation == "translation":
        T_icp = _translation_icp(source, target, init, cfg)
        result = reg.evaluate_registration(source, target, cfg.max_correspondence, T_icp)
    else:
        result = reg.registration_icp(
            source,
            target,
            cfg.max_correspondence,
            init,
            estimation,
            reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=cfg.iterations),
        )
        T_icp = np.asarray(result.transformation, np.float64)
    T1 = rigid_inverse(T_icp)  # part → scene
    f1, r1 = float(result.fitness), float(result.inlier_rmse)
    step = rigid_inverse(T0) @ T1  # the ICP step, in the part frame
    moved = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
    turned = float(np.degrees(np.arccos(np.clip((np.trace(step[:3, :3]) - 1.0) / 2.0, -1.0, 1.0))))
    reason = ""
    if f1 < f0 - cfg.fitness_tolerance or (f1 <= f0 and r1 >= r0):
        reason = "no better than the start"
    elif moved > cfg.max_translation:
        reason = f"moved {moved:.3f} m > max_translation"
    elif turned > cfg.max_rotation_deg:
        reason = f"turned {turned:.1f} deg > max_rotation_deg"
    extras = {"translation_m": moved, "rotation_deg": turned}
    ms = (time.perf_counter() - t0) * 1e3
    if reason:
        return Registration(T0, f0, r0, False, f0, r0, reason=reason, elapsed_ms=ms, extras=extras)
    return Registration(T1, f1, r1, True, f0, r0, elapsed_ms=ms, extras=extras)
