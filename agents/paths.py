"""Path following: a robot's commanded unicycle input at a tick for the path of its scenario.

The commands depend on simulated time and the robot's ESTIMATED pose only (no truth, no clock).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from beaconswarm.agents.scenario.schema import TAU, Robot, ThesisPath


class Command(NamedTuple):
    """A commanded unicycle input for one tick, and the waypoint index pursued next.

    ``target`` is the robot's only path state: pass the previous command's ``target`` back in
    at the next tick (start with 0). Thesis paths always return ``target = 0``.
    """

    v: float
    omega: float
    target: int


def _wrap(angle: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle, TAU)
    return math.pi if wrapped == -math.pi else wrapped


def path_command(
    robot: Robot, tick: int, dt: float, pose: Sequence[float] | np.ndarray, target: int = 0
) -> Command:
    """Commanded ``(v, omega)`` for the interval from tick ``tick`` to ``tick + 1``.

    ``pose`` (3,) is the robot's ESTIMATED (x, y, theta) — what the robot itself believes;
    only waypoint paths use it. ``target``: the waypoint index returned at the previous tick.
    Thesis path (Sec. 6.1.1): step ``floor(tick * dt / step)`` < ``straight_steps`` →
    (straight_speed, 0); then ``turn_steps`` steps of (turn_speed, turn_step / step)
    (1 m/s, 2.5 rad/s with the defaults); after that (0, 0) or keep turning.
    """
    path = robot.path
    if isinstance(path, ThesisPath):
        step = math.floor(tick * dt / path.step + 1e-9)
        turning = (path.turn_speed, path.turn_step / path.step)
        if step < path.straight_steps:
            return Command(path.straight_speed, 0.0, 0)
        if step < path.straight_steps + path.turn_steps or path.after == "turn":
            return Command(*turning, 0)
        return Command(0.0, 0.0, 0)

    x, y, theta = (float(c) for c in pose[:3])
    points, n = path.points, len(path.points)
    advanced = 0
    while True:  # skip every waypoint already within tolerance (at most one lap)
        if target >= n:
            if not path.loop:
                return Command(0.0, 0.0, n)
            target = 0
        gx, gy = points[target]
        distance = math.hypot(gx - x, gy - y)
        if distance > path.tolerance or advanced >= n:
            break
        target += 1
        advanced += 1
    error = _wrap(math.atan2(gy - y, gx - x) - theta)
    omega = max(-path.max_turn, min(path.max_turn, path.turn_gain * error))
    v = min(path.speed * max(0.0, math.cos(error)), distance / dt)
    return Command(v, omega, target)

