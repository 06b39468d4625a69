"""Plane geometry of bearings: angle wrapping and the bearing measurement model."""

from __future__ import annotations

import math

import numpy as np

from beaconswarm.agents.localization.checks import as_array

_TWO_PI = 2.0 * np.pi


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (-pi, pi]. Any shape.

    Angles within (-3 pi, 3 pi] (differences of wrapped angles) take a branch-free fast path;
    others go through ``mod``.
    """
    angle = np.asarray(angle, dtype=np.float64)
    if angle.size and (np.abs(angle) <= 3.0 * np.pi).all():  # the method: no dispatch through np.all
        wrapped = angle - _TWO_PI * (angle > np.pi)
        wrapped += _TWO_PI * (wrapped <= -np.pi)
        return wrapped
    return np.pi - np.mod(np.pi - angle, _TWO_PI)


def wrap(angle: float) -> float:
    """:func:`wrap_angle` of one float, in floats (the same arithmetic, bit for bit)."""
    if abs(angle) <= 3.0 * math.pi:
        wrapped = angle - _TWO_PI * (angle > math.pi)
        return wrapped + _TWO_PI * (wrapped <= -math.pi)
    return math.pi - (math.pi - angle) % _TWO_PI


def bearings_to(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bearings of ``points`` seen from ``pose``, counter-clockwise in the robot frame (Eq. 18 inverted).

    Parameters
    ----------
    pose : (..., 3) array of (x, y, theta).
    points : (..., N, 2) array.

    Returns
    -------
    (..., N) array of bearings in (-pi, pi].
    """
    pose = as_array(pose, "pose", trailing=(3,))
    points = as_array(points, "points", trailing=(2,))
    if points.ndim < 2:
        raise ValueError(f"points: expected shape (..., N, 2), got {points.shape}")
    dx = points[..., 0] - pose[..., None, 0]
    dy = points[..., 1] - pose[..., None, 1]
    return wrap_angle(np.arctan2(dy, dx) - pose[..., None, 2])
