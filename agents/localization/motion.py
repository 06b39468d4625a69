"""Differential-drive (unicycle) kinematics and dead reckoning (Sec. 3.5.2, Eqs. 27, 29).

Continuous model (Eq. 27): x' = v cos(theta), y' = v sin(theta), theta' = omega, with
v = r (w_R + w_L) / 2 and omega = r (w_R - w_L) / l for wheel radius r and axle length l.
Discretized over a step dt with the midpoint heading theta + omega dt / 2 (second order; exact
for straight steps and a close chord of circular arcs).
"""

from __future__ import annotations

import math

import numpy as np

from beaconswarm.agents.localization.checks import as_array
from beaconswarm.agents.localization.geometry import wrap, wrap_angle


def wheel_speeds_to_unicycle(w_right, w_left, wheel_radius: float, axle: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward speed v (m/s) and turn rate omega (rad/s) from wheel angular speeds (Eq. 27)."""
    if not wheel_radius > 0:
        raise ValueError(f"wheel_radius: must be > 0, got {wheel_radius}")
    if not axle > 0:
        raise ValueError(f"axle: must be > 0, got {axle}")
    w_right = as_array(w_right, "w_right")
    w_left = as_array(w_left, "w_left")
    return wheel_radius * (w_right + w_left) / 2.0, wheel_radius * (w_right - w_left) / axle


def unicycle_to_wheel_speeds(v, omega, wheel_radius: float, axle: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`wheel_speeds_to_unicycle`: (w_right, w_left) in rad/s."""
    v = as_array(v, "v")
    omega = as_array(omega, "omega")
    half = omega * axle / 2.0
    return (v + half) / wheel_radius, (v - half) / wheel_radius


def unicycle(pose: np.ndarray, v, omega, dt: float) -> np.ndarray:
    """One step of the unicycle (Eq. 29): pose (..., 3), v and omega broadcastable -> (..., 3)."""
    pose = as_array(pose, "pose", trailing=(3,))
    v = as_array(v, "v")
    omega = as_array(omega, "omega")
    mid = pose[..., 2] + 0.5 * omega * dt
    out = np.empty(np.broadcast_shapes(pose.shape, v.shape + (1,), omega.shape + (1,)))
    out[..., 0] = pose[..., 0] + v * dt * np.cos(mid)
    out[..., 1] = pose[..., 1] + v * dt * np.sin(mid)
    out[..., 2] = wrap_angle(pose[..., 2] + omega * dt)
    return out


def unicycle_jacobian(pose: np.ndarray, v: float, omega: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`unicycle` for one pose (3,): F = d pose' / d pose (3, 3), G = d pose' / d(v, omega) (3, 2)."""
    pose = as_array(pose, "pose", trailing=(3,))
    mid = pose[2] + 0.5 * omega * dt
    c, s = np.cos(mid), np.sin(mid)
    f = np.array([[1.0, 0.0, -v * dt * s], [0.0, 1.0, v * dt * c], [0.0, 0.0, 1.0]])
    g = np.array([[dt * c, -0.5 * v * dt * dt * s], [dt * s, 0.5 * v * dt * dt * c], [0.0, dt]])
    return f, g


def _unicycle_step(x: float, y: float, theta: float, v: float, omega: float, dt: float) -> tuple[float, ...]:
    """:func:`unicycle` and :func:`unicycle_jacobian` of one pose, in Python floats (Eq. 29).

    Returns (x', y', theta', f02, f12, g00, g01, g10, g11): the new pose and the entries of
    F = [[1, 0, f02], [0, 1, f12], [0, 0, 1]] and G = [[g00, g01], [g10, g11], [0, dt]] that are
    not constant. For a (3,) pose the numpy functions cost tens of us in dispatch and
    validation (``as_array``, ``wrap_angle``), this ~1 us; the operations are the same ones in the same order (and
    ``math.cos``/``math.sin`` are the same libm as ``np.cos``/``np.sin`` on float64), so the
    pose is bit for bit that of :func:`unicycle` (asserted in tests/agents/localization/test_motion.py).
    The caller passes floats: numpy scalars would make each operation several times slower.
    """
    mid = theta + 0.5 * omega * dt
    c, s = math.cos(mid), math.sin(mid)
    vdt = v * dt
    half = 0.5 * v * dt * dt
    return (x + vdt * c, y + vdt * s, wrap(theta + omega * dt),
            -vdt * s, vdt * c, dt * c, -half * s, dt * s, half * c)


def dead_reckoning(pose0: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Integrate odometry from ``pose0`` (..., 3) over speeds v, omega (..., T) -> poses (..., T + 1, 3)."""
    pose0 = as_array(pose0, "pose0", trailing=(3,))
    v = as_array(v, "v")
    omega = as_array(omega, "omega")
    if v.shape != omega.shape or v.ndim < 1:
        raise ValueError(f"v, omega: expected equal shapes (..., T), got {v.shape} and {omega.shape}")
    steps = v.shape[-1]
    poses = np.empty(np.broadcast_shapes(pose0.shape[:-1], v.shape[:-1]) + (steps + 1, 3))
    poses[..., 0, :] = pose0
    for k in range(steps):
        poses[..., k + 1, :] = unicycle(poses[..., k, :], v[..., k], omega[..., k], dt)
    return poses
