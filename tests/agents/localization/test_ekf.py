"""Intermittent EKF: pure prediction without observations, NEES consistency with ToTal observations."""

import numpy as np
import pytest
from scipy.stats import chi2

from agents.localization import (
    GATE_99,
    IntermittentEKF,
    bearings_to,
    covariance_trigger,
    error_trigger,
    total,
    total_covariance,
    unicycle,
    unicycle_jacobian,
)


def test_gate_constant_is_the_chi2_quantile():
    assert GATE_99 == pytest.approx(chi2.ppf(0.99, 3), rel=1e-12)


def test_no_observation_is_exactly_the_prediction():
    q = np.diag([0.01, 0.002])
    ekf = IntermittentEKF(np.array([0.1, 0.2, 0.3]), np.diag([1e-4, 2e-4, 3e-4]), q)
    x, p = ekf.x.copy(), ekf.P.copy()
    for v, omega in [(0.8, 0.0), (1.0, 2.5), (0.5, -1.0)]:
        ekf.predict(v, omega, 0.1)
        f, g = unicycle_jacobian(x, v, omega, 0.1)
        x = unicycle(x, v, omega, 0.1)
        p = f @ p @ f.T + g @ q @ g.T
        np.testing.assert_array_equal(ekf.x, x)
        np.testing.assert_allclose(ekf.P, p, rtol=0, atol=1e-18)


def test_nees_inside_the_95_percent_band_with_an_observation_each_step():
    rng = np.random.default_rng(42)
    beacons = np.array([[-1.0, 2.0], [3.0, 2.5], [1.0, -2.0]])
    runs, steps, dt = 200, 40, 0.1
    speed_var, bearing_var = 0.01, 1e-6
    nees = np.empty((runs, steps))
    accepted = 0
    for r in range(runs):
        truth = np.array([0.0, 0.0, 0.1])
        p0 = np.diag([1e-4, 1e-4, 1e-4])
        # No gate: this checks the filter's consistency itself (a gate keeps the rare bad
        # prediction that it protects, and lifts NEES by a few per cent).
        ekf = IntermittentEKF(truth + rng.multivariate_normal(np.zeros(3), p0), p0, speed_var, gate=None)
        for k in range(steps):
            truth = unicycle(truth, 0.8, 0.0, dt)
            ekf.predict(0.8 + rng.normal(0, np.sqrt(speed_var)), 0.0, dt)
            bearings = bearings_to(truth, beacons) + rng.normal(0, np.sqrt(bearing_var), 3)
            tri = total(beacons, bearings)
            z = np.array([*tri.position, tri.heading])
            accepted += ekf.update(z, total_covariance(beacons, bearings, 0.0, bearing_var))
            e = truth - ekf.x
            e[2] = np.angle(np.exp(1j * e[2]))
            nees[r, k] = e @ np.linalg.solve(ekf.P, e)
    assert accepted == runs * steps
    low, high = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    mean_per_step = nees.mean(axis=0)
    inside = (mean_per_step > low) & (mean_per_step < high)
    assert inside.mean() >= 0.85, (low, high, mean_per_step)
    assert 3 * 0.9 < nees.mean() < 3 * 1.1


def test_gate_rejects_an_outlier_and_leaves_the_state_unchanged():
    ekf = IntermittentEKF(np.zeros(3), np.eye(3) * 1e-4, 0.01, reset_after=None)
    x, p = ekf.x.copy(), ekf.P.copy()
    assert not ekf.update(np.array([1.0, 1.0, 0.0]), np.eye(3) * 1e-4)
    np.testing.assert_array_equal(ekf.x, x)
    np.testing.assert_array_equal(ekf.P, p)
    assert ekf.update(np.array([0.01, 0.0, 0.0]), np.eye(3) * 1e-4)


def test_lost_filter_reinitializes_after_consecutive_rejections_but_one_outlier_does_not():
    ekf = IntermittentEKF(np.zeros(3), np.eye(3) * 1e-4, 0.01, reset_after=3)
    far = np.array([0.3, 0.0, 0.0])  # e.g. the truth after wheel slip fooled the odometry
    r = np.eye(3) * 1e-4
    assert not ekf.update(far, r)
    assert ekf.update(np.array([0.001, 0.0, 0.0]), r)  # a consistent one clears the count
    assert not ekf.update(far, r) and not ekf.update(far, r)
    assert ekf.update(far, r)  # three rejected observations that agree: the filter was lost
    assert ekf.resets == 1
    np.testing.assert_array_equal(ekf.x, far)
    np.testing.assert_array_equal(ekf.P, r)


def test_scattered_outliers_never_reset():
    rng = np.random.default_rng(0)
    ekf = IntermittentEKF(np.zeros(3), np.eye(3) * 1e-4, 0.01, reset_after=3)
    r = np.eye(3) * 1e-4
    for _ in range(20):
        ekf.predict(0.0, 0.0, 0.1)
        assert not ekf.update(np.array([*rng.uniform(0.5, 3.0, 2) * rng.choice([-1, 1], 2), 0.0]), r)
    assert ekf.resets == 0


def test_heading_residual_wraps():
    ekf = IntermittentEKF(np.array([0.0, 0.0, np.pi - 0.01]), np.eye(3) * 1e-2, 0.01)
    assert ekf.update(np.array([0.0, 0.0, -np.pi + 0.01]), np.eye(3) * 1e-2)
    assert abs(abs(ekf.x[2]) - np.pi) < 0.02


def test_triggers():
    assert covariance_trigger(np.diag([3e-4, 2e-4, 1.0]), 0.02)
    assert not covariance_trigger(np.diag([1e-4, 2e-4, 1.0]), 0.02)
    assert error_trigger(np.array([0.0, 0.0, 0.0]), np.array([0.03, 0.0, 0.0]), 0.02)
    assert not error_trigger(np.array([0.0, 0.0, 0.0]), np.array([0.01, 0.0, 0.0]), 0.02)


def test_bad_input():
    with pytest.raises(ValueError, match="odometry_var"):
        IntermittentEKF(np.zeros(3), np.eye(3), np.eye(3))
    with pytest.raises(ValueError, match="P0"):
        IntermittentEKF(np.zeros(3), np.eye(2), 0.01)
