"""The thesis's localization parameters (Sec. 6.1; design notes): the one place for them."""

from __future__ import annotations

import numpy as np

#: Table 1: three beacons on a circle of radius 0.3 m around (0.5, 0.5), at pi/3, -pi/3, pi.
BEACON_ANGLES = (np.pi / 3, -np.pi / 3, np.pi)


def beacons_table1() -> np.ndarray:
    """Table 1 beacons, (3, 2)."""
    return np.array([[0.5 + 0.3 * np.cos(t), 0.5 + 0.3 * np.sin(t)] for t in BEACON_ANGLES])


def beacons_table2() -> np.ndarray:
    """Table 2 beacons (x radius 0.3, y radius 0.5), (3, 2)."""
    return np.array([[0.5 + 0.3 * np.cos(t), 0.5 + 0.5 * np.sin(t)] for t in BEACON_ANGLES])


DT = 0.1  # s per step
STRAIGHT_STEPS, STRAIGHT_SPEED = 10, 0.8  # m/s
TURN_STEPS, TURN_SPEED, TURN_DTHETA = 20, 1.0, 0.25  # m/s, rad per step
ODOMETRY_SPEED_VAR = 0.01  # R_w, (m/s)^2 on the measured forward speed
ODOMETRY_TURN_VAR = 0.0  # (rad/s)^2: the thesis models speed noise only
SLIP_STEPS = (23, 24)  # wheel slip: the odometry reports extra forward speed
SLIP_EXTRA_SPEED = 1.0  # m/s added to the measured speed during slip (DR RMSE ~0.10 m, design notes)
BEARING_VAR = 0.001  # sigma_A^2, rad^2 (0.01 in Fig. 44)
BEACON_VAR = 0.01  # sigma_B^2, m^2, for the variance maps
TRIGGER_THRESHOLD = 0.02  # m
MAP_STEP = 0.001  # m: the variance maps' grid
MAP_SATURATION = 1.0  # m^2, for display


def typical_trajectory(dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's typical trajectory (Sec. 6.1.1): commanded (v, omega), each (30,).

    Ten straight steps at 0.8 m/s, then twenty steps at 1 m/s turning 0.25 rad per step,
    from (0, 0) with heading 0.
    """
    v = np.r_[np.full(STRAIGHT_STEPS, STRAIGHT_SPEED), np.full(TURN_STEPS, TURN_SPEED)]
    omega = np.r_[np.zeros(STRAIGHT_STEPS), np.full(TURN_STEPS, TURN_DTHETA / dt)]
    return v, omega
