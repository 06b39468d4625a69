"""Unicycle kinematics: wheel speeds, exact straight steps, Jacobians against finite differences."""

import numpy as np
import pytest

from beaconswarm.agents.localization import dead_reckoning, unicycle, unicycle_jacobian, unicycle_to_wheel_speeds, wheel_speeds_to_unicycle


def test_wheel_speeds_round_trip_and_eq27():
    v, omega = wheel_speeds_to_unicycle(10.0, 6.0, wheel_radius=0.05, axle=0.2)
    assert v == pytest.approx(0.05 * 16 / 2)
    assert omega == pytest.approx(0.05 * 4 / 0.2)
    wr, wl = unicycle_to_wheel_speeds(v, omega, 0.05, 0.2)
    assert (wr, wl) == pytest.approx((10.0, 6.0))


def test_straight_and_turning_steps():
    pose = unicycle(np.array([1.0, 2.0, np.pi / 2]), 0.8, 0.0, 0.1)
    np.testing.assert_allclose(pose, [1.0, 2.08, np.pi / 2], atol=1e-15)
    # midpoint rule: each turning step is a chord of heading theta + dtheta/2, so 100 steps of
    # 2 pi / 100 trace a closed regular polygon and end where they started
    steps = 100
    poses = dead_reckoning(np.zeros(3), np.full(steps, 1.0), np.full(steps, 2 * np.pi / steps / 0.1), 0.1)
    assert np.hypot(*poses[-1, :2]) < 1e-12
    radius = 0.1 / (2 * np.sin(np.pi / steps))  # circumradius of the polygon of side v dt
    np.testing.assert_allclose(np.hypot(poses[:, 0], poses[:, 1] - radius), radius, rtol=1e-9)


def test_jacobians_match_finite_differences():
    pose, v, omega, dt = np.array([0.3, -0.2, 0.9]), 0.7, 1.3, 0.1
    f, g = unicycle_jacobian(pose, v, omega, dt)
    h = 1e-7
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        np.testing.assert_allclose(f[:, k], (unicycle(pose + e, v, omega, dt) - unicycle(pose - e, v, omega, dt)) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(g[:, 0], (unicycle(pose, v + h, omega, dt) - unicycle(pose, v - h, omega, dt)) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(g[:, 1], (unicycle(pose, v, omega + h, dt) - unicycle(pose, v, omega - h, dt)) / (2 * h), atol=1e-7)


def test_bad_input():
    with pytest.raises(ValueError, match="axle"):
        wheel_speeds_to_unicycle(1.0, 1.0, 0.05, 0.0)
    with pytest.raises(ValueError, match="pose"):
        unicycle(np.zeros(2), 1.0, 0.0, 0.1)


def test_float_step_is_bitwise_the_numpy_step():
    """The EKF's float path (``_unicycle_step``) gives exactly ``unicycle``'s pose and
    ``unicycle_jacobian``'s entries."""
    from beaconswarm.agents.localization.motion import _unicycle_step

    rng = np.random.default_rng(5)
    for _ in range(2000):
        pose = rng.uniform(-4.0, 4.0, 3) * np.array([1.0, 1.0, 3.0])  # headings beyond +-pi too
        v, omega, dt = rng.uniform(-1.0, 1.0), rng.uniform(-4.0, 4.0), rng.choice([0.1, 0.05, 0.37])
        nx, ny, nth, f02, f12, g00, g01, g10, g11 = _unicycle_step(*pose.tolist(), v, omega, dt)
        f, g = unicycle_jacobian(pose, v, omega, dt)
        np.testing.assert_array_equal([nx, ny, nth], unicycle(pose, v, omega, dt))
        np.testing.assert_array_equal(f, [[1.0, 0.0, f02], [0.0, 1.0, f12], [0.0, 0.0, 1.0]])
        np.testing.assert_array_equal(g, [[g00, g01], [g10, g11], [0.0, dt]])
