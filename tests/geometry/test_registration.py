"""dme.geometry.registration: a known rigid transform is recovered; bad fits report low fitness; guards hold."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dme.geometry.registration import RegistrationConfig, evaluate_part_frame, refine_part_frame, rigid_inverse


def _handle(rng: np.random.Generator, n: int = 1500) -> np.ndarray:
    """A bar handle on two posts in front of a 12 × 8 cm plate (part frame, metres): well constrained for ICP."""
    plate = np.column_stack([rng.uniform(-0.06, 0.06, n), rng.uniform(-0.04, 0.04, n), np.zeros(n)])
    u = rng.uniform(0, 2 * np.pi, n)
    bar = np.column_stack([rng.uniform(-0.05, 0.05, n), 0.008 * np.cos(u), 0.035 + 0.008 * np.sin(u)])
    posts = np.column_stack(
        [np.where(rng.random(n) < 0.5, -0.045, 0.045) + 0.006 * np.cos(u), 0.006 * np.sin(u), rng.uniform(0, 0.035, n)]
    )
    return np.concatenate([plate, bar, posts])


def _pose(rotvec_deg: tuple[float, float, float], t: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.radians(rotvec_deg)).as_matrix()
    T[:3, 3] = t
    return T


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def _rotation_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).magnitude()))


def test_known_rigid_transform_is_recovered() -> None:
    rng = np.random.default_rng(0)
    lib = _handle(rng)
    truth = _pose((10.0, -25.0, 70.0), (0.4, -0.2, 0.9))
    obs = _apply(truth, _handle(np.random.default_rng(1), 800)) + rng.normal(0, 0.0005, (2400, 3))
    start = truth @ _pose((3.0, -4.0, 5.0), (0.008, -0.006, 0.005))  # a frame a few degrees and ~1 cm off
    reg = refine_part_frame(lib, obs, start)
    assert reg.refined, reg.reason
    assert np.linalg.norm(reg.transform[:3, 3] - truth[:3, 3]) < 0.002
    assert _rotation_error_deg(reg.transform, truth) < 1.0
    assert reg.fitness > 0.95 and reg.rmse < 0.003
    assert reg.fitness >= reg.initial_fitness and reg.rmse < 0.5 * reg.initial_rmse
    assert np.linalg.norm(start[:3, 3] - truth[:3, 3]) > 0.009  # the start really was off


def test_point_to_point_also_recovers() -> None:
    rng = np.random.default_rng(2)
    lib = _handle(rng)
    truth = _pose((0.0, 0.0, 40.0), (0.1, 0.2, 0.3))
    start = truth @ _pose((0.0, 0.0, 4.0), (0.005, 0.0, 0.0))
    reg = refine_part_frame(lib, _apply(truth, lib), start, RegistrationConfig(estimation="point_to_point"))
    assert reg.refined and np.linalg.norm(reg.transform[:3, 3] - truth[:3, 3]) < 0.002


def test_bad_fit_reports_low_fitness_and_keeps_the_start() -> None:
    rng = np.random.default_rng(3)
    lib = _handle(rng)
    sphere = rng.normal(size=(1500, 3))
    obs = 0.15 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True)  # a 15 cm ball around the part origin
    start = np.eye(4)
    reg = refine_part_frame(lib, obs, start)
    assert reg.fitness < 0.2
    far = refine_part_frame(lib, _apply(_pose((0, 0, 0), (0.3, 0, 0)), lib), start)  # 30 cm away: no inlier
    assert far.fitness == 0.0 and not far.refined and np.array_equal(far.transform, start)


def test_large_moves_are_refused() -> None:
    rng = np.random.default_rng(4)
    lib = _handle(rng)
    truth = _pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    start = _pose((0.0, 0.0, 0.0), (0.012, 0.0, 0.0))
    cfg = RegistrationConfig(max_translation=0.004)
    reg = refine_part_frame(lib, _apply(truth, lib), start, cfg)
    assert not reg.refined and "max_translation" in reg.reason
    assert np.array_equal(reg.transform, start) and reg.extras["translation_m"] > 0.008


def test_too_few_points_and_bad_input() -> None:
    lib = _handle(np.random.default_rng(5))
    reg = refine_part_frame(lib, lib[:3], np.eye(4))
    assert not reg.refined and reg.reason == "too few points"
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        refine_part_frame(lib[:, :2], lib, np.eye(4))
    with pytest.raises(ValueError, match="finite"):
        refine_part_frame(lib, np.full((20, 3), np.nan), np.eye(4))
    with pytest.raises(ValueError, match="not a rotation"):
        refine_part_frame(lib, lib, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="max_correspondence"):
        RegistrationConfig(max_correspondence=0)


def test_rigid_inverse() -> None:
    T = _pose((20.0, 30.0, -40.0), (1.0, 2.0, 3.0))
    assert np.allclose(rigid_inverse(T) @ T, np.eye(4))


def test_evaluate_scores_the_frame_as_it_is() -> None:
    lib = _handle(np.random.default_rng(6))
    truth = _pose((0.0, 10.0, 0.0), (0.2, 0.0, 0.0))
    good = evaluate_part_frame(lib, _apply(truth, lib), truth)
    off = evaluate_part_frame(lib, _apply(truth, lib), truth @ _pose((0, 0, 0), (0.0, 0.0, 0.03)))
    assert good.method == "none" and not good.refined and np.array_equal(good.transform, truth)
    assert good.fitness == 1.0 and good.rmse < 0.003  # voxel centroids of the two down-samplings differ
    assert off.rmse > 2 * good.rmse and off.fitness < good.fitness


def test_translation_only_recovers_an_offset_and_keeps_the_rotation() -> None:
    rng = np.random.default_rng(7)
    lib = _handle(rng)
    truth = _pose((15.0, 0.0, 30.0), (0.3, 0.1, 0.5))
    start = truth @ _pose((0.0, 0.0, 0.0), (0.008, -0.006, 0.004))
    cfg = RegistrationConfig(estimation="translation")
    reg = refine_part_frame(lib, _apply(truth, _handle(np.random.default_rng(8), 800)), start, cfg)
    assert reg.refined, reg.reason
    assert np.linalg.norm(reg.transform[:3, 3] - truth[:3, 3]) < 0.002
    np.testing.assert_allclose(reg.transform[:3, :3], start[:3, :3], atol=1e-12)
