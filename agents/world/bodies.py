"""Body models: how the world moves an agent's TRUE pose from its actuation, one tick at a time.

Each model advances a group of agents at once: poses (n, 3) ``[x, y, theta]`` and the
actuations (n, 2) they sent in their ``Done`` -> new poses (n, 3) and what was executed
(n, 2) ``[v, omega]`` (the odometry sensor's input). Motion noise comes from the world's RNG,
drawn in the world's agent order, so the run stays a function of the seed.

- ``static``: never moves (beacons).
- ``unicycle``: wheel speeds ``[w_right, w_left]`` (rad/s) -> ``(v, omega)`` (Eq. 27) plus
  N(0, motion_speed_noise), N(0, motion_turn_noise), integrated by Eq. 29.
- ``holonomic``: a velocity ``[vx, vy]`` (m/s) executed exactly; theta follows the direction of
  motion (unchanged while still). ``v`` is the speed, ``omega`` the turn of the heading per s.
- ``quadrotor``: the planar quadrotor at constant altitude (Sec. 3.5.3,
  :mod:`agents.localization.quadrotor`): actuations ``[phi, theta, r]`` (roll, pitch in rad, yaw
  rate in rad/s) executed with N(0, motion_speed_noise) on roll and pitch and
  N(0, motion_turn_noise) on the yaw rate, integrated by :func:`~agents.localization.quadrotor.step`;
  its velocity is state the world keeps (``velocity = True``: the model takes and returns it);
  executed (n, 3) is the inputs as flown (the odometry sensor's input).

A model's function reads ``actuation_width`` actuation values (its attribute; 2 if it has none),
and one with ``velocity = True`` is called ``advance(poses, actuations, agents, dt, rng, velocity)``
with the bodies' velocities (n, 2) and returns ``(poses, executed, velocity)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from beaconswarm.agents.localization import quadrotor, unicycle, wrap_angle


def advance_static(poses: np.ndarray, actuations: np.ndarray, agents: Sequence[Any], dt: float,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Static bodies: poses unchanged, nothing executed."""
    return poses, np.zeros((len(poses), 2))


def advance_unicycle(poses: np.ndarray, actuations: np.ndarray, agents: Sequence[Any], dt: float,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Unicycles (Eqs. 27, 29): ``actuations`` (n, 2) wheel speeds, ``agents`` their ``Robot``s."""
    n = len(poses)
    radius = np.array([a.wheel_radius for a in agents], dtype=float)
    axle = np.array([a.axle for a in agents], dtype=float)
    v = radius * (actuations[:, 0] + actuations[:, 1]) / 2.0 if n else np.zeros(0)
    omega = radius * (actuations[:, 0] - actuations[:, 1]) / axle if n else np.zeros(0)
    # One fixed-shape draw per tick for the whole group keeps the stream a function of the seed.
    noise = rng.standard_normal((n, 2))
    v = v + noise[:, 0] * np.sqrt([a.motion_speed_noise for a in agents])
    omega = omega + noise[:, 1] * np.sqrt([a.motion_turn_noise for a in agents])
    if not n:
        return poses, np.zeros((0, 2))
    return unicycle(poses, v, omega, dt), np.stack([v, omega], axis=-1)


def advance_holonomic(poses: np.ndarray, actuations: np.ndarray, agents: Sequence[Any], dt: float,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Holonomic points: ``actuations`` (n, 2) velocities ``[vx, vy]`` (m/s), executed exactly."""
    out = poses.copy()
    out[:, :2] += actuations * dt
    speed = np.hypot(actuations[:, 0], actuations[:, 1])
    moving = speed > 0
    heading = np.where(moving, np.arctan2(actuations[:, 1], actuations[:, 0]), poses[:, 2])
    out[:, 2] = heading
    turn = wrap_angle(heading - poses[:, 2]) / dt if len(poses) else np.zeros(0)
    return out, np.stack([speed, turn], axis=-1) if len(poses) else np.zeros((0, 2))


def advance_quadrotor(poses: np.ndarray, actuations: np.ndarray, agents: Sequence[Any], dt: float,
                      rng: np.random.Generator, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Planar quadrotors (Sec. 3.5.3): ``actuations`` (n, 3) ``[phi, theta, r]``, ``velocity``
    (n, 2) -> (poses (n, 3), inputs as flown (n, 3), velocity (n, 2))."""
    n = len(poses)
    noise = rng.standard_normal((n, 3))  # one fixed-shape draw per tick, as the unicycles'
    if not n:
        return poses, np.zeros((0, 3)), velocity
    tilt = np.sqrt([a.motion_speed_noise for a in agents])
    turn = np.sqrt([a.motion_turn_noise for a in agents])
    flown = actuations[:, :3] + noise * np.stack([tilt, tilt, turn], axis=-1)
    state = quadrotor.step(np.concatenate([poses, velocity], axis=1), flown, dt)
    return state[:, :3], flown, state[:, 3:]


advance_quadrotor.velocity = True  # type: ignore[attr-defined]
advance_quadrotor.actuation_width = 3  # type: ignore[attr-defined]

#: Actuation values a body model reads (the widest: the quadrotor's three).
ACTUATION_WIDTH = 3

#: Body model name -> advance function: the built-in ones, then those registered by plug-ins.
MODELS = {
    "static": advance_static,
    "unicycle": advance_unicycle,
    "holonomic": advance_holonomic,
    "quadrotor": advance_quadrotor,
}


def register(name: str, advance: Any) -> None:
    """Add a plug-in body model: ``advance(poses, actuations, agents, dt, rng) -> (poses, executed)``
    with the shapes of :func:`advance_unicycle`."""
    if name in MODELS:
        raise ValueError(f"body model {name!r} exists already")
    MODELS[name] = advance

