"""Sensor models: the robots' truncated exponential (Eqs. 36/57), the static range model
(Eqs. 48-50) and the joint detection of independent sensors (Eqs. 32, 52)."""

from __future__ import annotations

import numpy as np

from beaconswarm.agents.coverage.params import RangeSensorParams, SensingParams


def _points(points: np.ndarray, name: str = "points") -> np.ndarray:
    array = np.asarray(points, dtype=float)
    if array.ndim == 1 and array.shape == (2,):
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"{name} must be (M, 2), got shape {np.shape(points)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def detection_at_distance(distance: np.ndarray, params: SensingParams) -> np.ndarray:
    """Eq. 36 as a function of r = |x - s_i|: p0 exp(-lambda r) if r <= D, else 0 (any shape)."""
    distance = np.asarray(distance, dtype=float)
    return np.where(distance <= params.radius, params.p0 * np.exp(-params.lam * distance), 0.0)


def detection_probability(points: np.ndarray, sensor: np.ndarray, params: SensingParams) -> np.ndarray:
    """Eq. 36: p_i(x) = p0 exp(-lambda |x - s_i|) if |x - s_i| <= D, else 0. (M, 2), (2,) -> (M,)."""
    points = _points(points)
    return detection_at_distance(np.linalg.norm(points - np.asarray(sensor, dtype=float).reshape(1, 2), axis=1), params)


def joint_detection(points: np.ndarray, sensors: np.ndarray, params: SensingParams) -> np.ndarray:
    """Eq. 32: P(x, s) = 1 - prod_i [1 - p_i(x)], sensors independent. (M, 2), (N, 2) -> (M,)."""
    points = _points(points)
    sensors = np.asarray(sensors, dtype=float).reshape(-1, 2)
    miss = np.ones(len(points))
    for s in sensors:
        miss *= 1.0 - detection_probability(points, s, params)
    return 1.0 - miss


def sensor_mass(params: SensingParams) -> float:
    """One sensor's detection mass with R = 1, disk inside Omega (Li-Cassandras check).

    int_{|x - s| <= D} p0 e^{-lambda |x - s|} dx = 2 pi p0 [1 - e^{-lambda D}(1 + lambda D)] / lambda^2,
    which tends to p0 pi D^2 as lambda -> 0 (the series is used there to avoid cancellation).
    """
    lam, D, p0 = params.lam, params.radius, params.p0
    x = lam * D
    if x < 1e-3:
        # 1 - e^{-x}(1 + x) = x^2/2 - x^3/3 + x^4/8 - ...
        return 2.0 * np.pi * p0 * D * D * (0.5 - x / 3.0 + x * x / 8.0)
    return 2.0 * np.pi * p0 * (1.0 - np.exp(-x) * (1.0 + x)) / lam**2


def range_coverage(points: np.ndarray, sensor: np.ndarray, params: RangeSensorParams) -> np.ndarray:
    """Eq. 50, the probabilistic range model of a static sensor. (M, 2), (2,) -> (M,).

    d is the Euclidean distance (Eq. 48 as printed drops the sum and the square root);
    alpha = d - (r - r_l); C = 1 for d <= r - r_l, exp(-lambda alpha^beta) up to r + r_l, then 0.
    """
    points = _points(points)
    d = np.linalg.norm(points - np.asarray(sensor, dtype=float).reshape(1, 2), axis=1)
    inner, outer = params.r - params.r_l, params.r + params.r_l
    alpha = np.clip(d - inner, 0.0, None)
    middle = np.exp(-params.lam * alpha**params.beta)
    return np.where(d <= inner, 1.0, np.where(d < outer, middle, 0.0))


def joint_range_coverage(points: np.ndarray, sensors: np.ndarray, params: RangeSensorParams) -> np.ndarray:
    """Eq. 52: C_xy(k) = 1 - prod_j [1 - C_xy(s_j)]. (M, 2), (K, 2) -> (M,)."""
    points = _points(points)
    miss = np.ones(len(points))
    for s in np.asarray(sensors, dtype=float).reshape(-1, 2):
        miss *= 1.0 - range_coverage(points, s, params)
    return 1.0 - miss
