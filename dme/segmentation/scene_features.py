"""Where a candidate sits in the scene: the features φ of ψ_feat = sigmoid(wᵀφ) and the logistic fit of w.

    from dme.segmentation.scene_features import candidate_features, fit_feature_weights
    phi = candidate_features(scene.points, candidates, scene.sensor_origin)   # (C, 5)
    w = fit_feature_weights(phi, positive)                                     # bias last

φ = [facing the sensor (cos of the angle between the body normal and the line to the sensor), on the object's front
(that angle < 45°), reach from an imaginary 170 cm person (distance to a shoulder 0.2 m below the sensor), distance
from the central view ray, 1]; w is fitted by logistic regression on the candidates of training scenes (IoU ≥ 0.5
with a labelled part = positive).

Run the tests: ``pytest tests/segmentation/test_ranking.py``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dme.segmentation.frames import UP

N_FEATURES = 5  # facing, front, reach, view-ray distance, bias
SHOULDER_BELOW_SENSOR_M = 0.2


def scene_features(
    scene_points: np.ndarray,
    centroids: np.ndarray,
    body_normals: np.ndarray,
    sensor_origin: np.ndarray,
    up: np.ndarray = UP,
    view_target: np.ndarray | None = None,
) -> np.ndarray:
    """(C, 5) φ per candidate: [cos(body normal, line to sensor), that angle < 45°, reach (m) from a 170 cm person's
    shoulder (0.2 m below the sensor), distance (m) from the central view ray, 1].

    The central view ray runs from the sensor to ``view_target`` (default: the centroid of the scene points, where
    a sensor pointed at the object looks).
    """
    c = np.asarray(centroids, np.float64).reshape(-1, 3)
    o = np.asarray(sensor_origin, np.float64)
    to_sensor = o - c
    dist = np.linalg.norm(to_sensor, axis=1, keepdims=True)
    facing = np.sum(np.asarray(body_normals, np.float64).reshape(-1, 3) * to_sensor / np.maximum(dist, 1e-9), axis=1)
    front = (facing > np.cos(np.radians(45.0))).astype(np.float64)
    shoulder = o - SHOULDER_BELOW_SENSOR_M * np.asarray(up, np.float64)
    reach = np.linalg.norm(c - shoulder, axis=1)
    target = np.asarray(scene_points, np.float64).mean(axis=0) if view_target is None else np.asarray(view_target)
    ray = target - o
    ray /= max(float(np.linalg.norm(ray)), 1e-9)
    rel = c - o
    off_ray = np.linalg.norm(rel - np.outer(rel @ ray, ray), axis=1)
    return np.stack([facing, front, reach, off_ray, np.ones(len(c))], axis=1)


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -50, 50)))


def candidate_features(
    scene_points: np.ndarray, candidates: Sequence[object], sensor_origin: np.ndarray | None
) -> np.ndarray:
    """:func:`scene_features` of candidates (objects with ``points`` and ``body_normal``)."""
    if not candidates:
        return np.zeros((0, N_FEATURES))
    origin = np.zeros(3) if sensor_origin is None else np.asarray(sensor_origin, np.float64)
    cents = np.stack([np.asarray(c.points, np.float64).mean(axis=0) for c in candidates])  # type: ignore[attr-defined]
    normals = np.stack([c.body_normal for c in candidates])  # type: ignore[attr-defined]
    return scene_features(scene_points, cents, normals, origin)


def fit_feature_weights(features: np.ndarray, positive: np.ndarray, c: float = 1.0) -> np.ndarray:
    """Logistic-regression weights w (bias last) for ψ_feat from training candidates' features and labels."""
    from sklearn.linear_model import LogisticRegression

    y = np.asarray(positive, bool)
    if y.all() or not y.any():
        return np.zeros(N_FEATURES)
    lr = LogisticRegression(C=c, max_iter=1000)
    lr.fit(np.asarray(features)[:, :-1], y)
    return np.concatenate([lr.coef_[0], lr.intercept_])
