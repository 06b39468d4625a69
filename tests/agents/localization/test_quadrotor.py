"""Planar quadrotor (Sec. 3.5.3) and its intermittent EKF (issue 16): model, Jacobians, consistency, Monte Carlo.

Each Monte Carlo band is stated with the sample size that justifies it; the numbers measured
with the seeds used are in the docstrings.
"""

import math

import numpy as np
import pytest
from scipy.stats import chi2

from beaconswarm.agents.localization import params
from beaconswarm.agents.localization.geometry import wrap_angle
from beaconswarm.agents.localization.quadrotor import (
    GRAVITY,
    INPUT_VAR,
    P0,
    QuadrotorEKF,
    _drag_factors,
    body_acceleration,
    figure_eight,
    integrate,
    monte_carlo,
    step,
    step_jacobian,
    thrust_direction,
)

DT = params.DT
FAR_BEACONS = np.array([[-1.0, 2.0], [3.0, 2.5], [1.0, -2.0]])  # ToTal's covariance is accurate here


def _band99(n: int, dof: int = 5) -> tuple[float, float]:
    """Two-sided 99 % band of the mean of n independent chi2(dof) NEES values: chi2(dof n) / n."""
    lo, hi = chi2.ppf([0.005, 0.995], dof * n) / n
    return float(lo), float(hi)


def _nees(e: np.ndarray, P: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])


def _wrapped(e: np.ndarray) -> np.ndarray:
    e = np.array(e, dtype=float)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


# --- the model of Sec. 3.5.3 and its reduction ---------------------------------------------------


def _rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi), body to world (Z-Y-X Euler angles, as the thesis's Euler-rate rows)."""
    cf, sf, ct, st, cp, sp = map(float, (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)))
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return rz @ ry @ rx


def test_thrust_rows_are_the_rotation_and_the_printed_v_y_row_is_wrong():
    """The coefficients of T/m in the translational rows are -R e_z; the thesis prints the v_y
    row with ``+ sin phi cos psi`` (erratum): it disagrees with the rotation at non-zero roll."""
    rng = np.random.default_rng(0)
    for phi, theta, psi in rng.uniform(-0.6, 0.6, (20, 3)) * [1, 1, 5]:
        expected = -_rotation(phi, theta, psi) @ [0.0, 0.0, 1.0]
        np.testing.assert_allclose(thrust_direction(phi, theta, psi), expected, atol=1e-15)
        printed_vy = -(np.sin(psi) * np.sin(theta) * np.cos(phi) + np.sin(phi) * np.cos(psi))
        assert abs(printed_vy - expected[1]) > 1e-3


def test_altitude_hold_reduction():
    """With T/m = g / (cos phi cos theta) the vertical row balances gravity (v_z' = 0), and the
    horizontal thrust is R(psi) b(phi, theta): b is the yaw-frame acceleration."""
    rng = np.random.default_rng(1)
    for phi, theta, psi in rng.uniform(-0.5, 0.5, (20, 3)) * [1, 1, 6]:
        accel = thrust_direction(phi, theta, psi) * GRAVITY / (np.cos(phi) * np.cos(theta))
        assert accel[2] + GRAVITY == pytest.approx(0.0, abs=1e-12)  # v_z' = g - cos(theta) cos(phi) T/m
        c, s = np.cos(psi), np.sin(psi)
        np.testing.assert_allclose(accel[:2], np.array([[c, -s], [s, c]]) @ body_acceleration(phi, theta), atol=1e-12)


def test_euler_rate_rows_give_the_yaw_rate():
    """The thesis's Euler-rate rows with roll and pitch held (phi' = theta' = 0) force
    q = r tan(phi), p = -r tan(theta) / cos(phi), and then psi' = r / (cos phi cos theta)."""
    for phi, theta, r in [(0.3, -0.2, 0.7), (-0.4, 0.5, -1.1), (0.0, 0.0, 0.4)]:
        q = r * np.tan(phi)
        p = -r * np.tan(theta) / np.cos(phi)
        w = np.array([[1, np.sin(phi) * np.tan(theta), np.cos(phi) * np.tan(theta)],
                      [0, np.cos(phi), -np.sin(phi)],
                      [0, np.sin(phi) / np.cos(theta), np.cos(phi) / np.cos(theta)]])
        np.testing.assert_allclose(w @ [p, q, r], [0.0, 0.0, r / (np.cos(phi) * np.cos(theta))], atol=1e-15)
        state = step(np.zeros(5), [phi, theta, r], DT)
        assert state[2] == pytest.approx(r / (np.cos(phi) * np.cos(theta)) * DT, abs=1e-15)


def test_step_is_exact_without_yaw_and_second_order_with_it():
    """Constant tilt, no yaw rate: the step is the exact solution (constant acceleration, exact
    linear drag), so one step equals 1000 substeps. With a yaw rate the midpoint heading makes the
    one-step error O(dt^3): halving dt divides it by ~8."""
    s0 = np.array([0.2, -0.1, 0.4, 0.5, -0.3])
    for drag in (0.0, 0.7):
        u = np.array([0.05, -0.08, 0.0])
        fine = integrate(s0, np.tile(u, (1000, 1)), DT / 1000, drag)[-1]
        np.testing.assert_allclose(step(s0, u, DT, drag), fine, rtol=0, atol=1e-12)
        if drag == 0.0:
            a = body_acceleration(0.05, -0.08)
            c, s = np.cos(0.4), np.sin(0.4)
            a = np.array([c * a[0] - s * a[1], s * a[0] + c * a[1]])
            np.testing.assert_allclose(step(s0, u, DT)[:2], s0[:2] + s0[3:] * DT + 0.5 * a * DT ** 2, atol=1e-15)
    u = np.array([0.05, -0.08, 2.0])
    errs = []
    for dt in (DT, DT / 2):
        fine = integrate(s0, np.tile(u, (2000, 1)), dt / 2000, 0.3)[-1]
        errs.append(np.abs(step(s0, u, dt, 0.3) - fine)[[0, 1, 3, 4]].max())
    assert 6.0 < errs[0] / errs[1] < 10.0, errs


def test_drag_series_matches_the_closed_form():
    for dt in (0.1, 0.05):
        for kd in (9e-4, 9.99e-4, 1e-3, 1.1e-3):
            drag = kd / dt
            decay, alpha, beta = _drag_factors(drag, dt)
            exact_alpha = -math.expm1(-kd) / drag
            exact_beta = (kd + math.expm1(-kd)) / drag ** 2
            assert decay == math.exp(-kd)
            assert alpha == pytest.approx(exact_alpha, rel=1e-14)
            assert beta == pytest.approx(exact_beta, rel=1e-9)  # the closed form loses ~eps/kd here
    assert _drag_factors(0.0, 0.1) == (1.0, 0.1, 0.5 * 0.1 * 0.1)


@pytest.mark.parametrize("drag", [0.0, 0.5])
def test_jacobians_match_finite_differences(drag):
    """F and G against central differences (h = 1e-6; truncation ~h^2, rounding ~eps/h): 1e-8."""
    h = 1e-6
    cases = [(np.array([0.3, -0.2, 0.9, 0.6, -0.4]), np.array([0.12, -0.2, 1.3])),
             (np.array([0.7, 0.4, -2.5, -0.3, 0.8]), np.array([-0.3, 0.25, -0.8])),
             (np.array([0.0, 0.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0]))]
    for state, u in cases:
        F, G = step_jacobian(state, u, DT, drag)
        for k in range(5):
            e = np.zeros(5)
            e[k] = h
            fd = _wrapped(step(state + e, u, DT, drag) - step(state - e, u, DT, drag)) / (2 * h)
            np.testing.assert_allclose(F[:, k], fd, rtol=0, atol=1e-8)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            fd = _wrapped(step(state, u + e, DT, drag) - step(state, u - e, DT, drag)) / (2 * h)
            np.testing.assert_allclose(G[:, k], fd, rtol=0, atol=1e-8)


def test_step_broadcasts_and_checks_its_input():
    states = np.random.default_rng(2).normal(size=(4, 3, 5))
    u = np.array([0.1, -0.1, 0.5])
    out = step(states, u, DT)
    assert out.shape == (4, 3, 5)
    np.testing.assert_array_equal(out[2, 1], step(states[2, 1], u, DT))
    with pytest.raises(ValueError, match="state"):
        step(np.zeros(3), u, DT)
    with pytest.raises(ValueError, match="drag"):
        step(np.zeros(5), u, DT, drag=-1.0)


def test_figure_eight_tracks_its_path():
    truth, u = figure_eight()
    assert truth.shape == (81, 5) and u.shape == (80, 3)
    np.testing.assert_allclose(integrate(truth[0], u, DT), truth, atol=1e-15)
    w = 2 * np.pi / 8.0
    t = np.arange(81) * DT
    path = np.stack([0.5 + 0.3 * np.sin(2 * w * t), 0.5 + 0.4 * np.sin(w * t)], axis=-1)
    assert np.abs(truth[:, :2] - path).max() < 0.01
    speed = np.hypot(truth[:, 3], truth[:, 4])
    assert 0.5 < speed.max() < 0.6
    assert np.degrees(np.abs(u[:, :2]).max()) > 4.0  # the tilt is what moves it
    np.testing.assert_allclose(np.diff(np.unwrap(truth[:, 2])), 0.3 * DT, atol=1e-12)


# --- the EKF -------------------------------------------------------------------------------------


def test_no_observation_is_exactly_the_prediction():
    q = np.diag([1e-4, 2e-4, 3e-3])
    ekf = QuadrotorEKF(np.array([0.1, 0.2, 3.1, 0.4, -0.2]), P0, q, drag=0.2)
    x, p = ekf.x.copy(), ekf.P.copy()
    for u in ([0.1, -0.05, 0.8], [-0.2, 0.1, -0.3], [0.0, 0.0, 0.0]):
        ekf.predict(u, DT)
        F, G = step_jacobian(x, u, DT, 0.2)
        np.testing.assert_allclose(ekf.x, step(x, u, DT, 0.2), rtol=0, atol=1e-15)
        x = ekf.x.copy()
        p = F @ p @ F.T + G @ q @ G.T
        np.testing.assert_allclose(ekf.P, p, rtol=0, atol=1e-18)
        np.testing.assert_array_equal(ekf.F, F)
        np.testing.assert_allclose(ekf.Q, G @ q @ G.T, rtol=0, atol=1e-18)
    assert -np.pi < ekf.x[2] <= np.pi
    np.testing.assert_array_equal(ekf.pose, ekf.x[:3])
    np.testing.assert_array_equal(ekf.pose_covariance, ekf.P[:3, :3])


def test_update_is_the_kalman_update_with_a_wrapped_heading():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 5))
    P = a @ a.T * 1e-3 + np.eye(5) * 1e-4
    x = np.array([0.4, 0.6, np.pi - 0.01, 0.3, -0.1])
    ekf = QuadrotorEKF(x, P, INPUT_VAR, gate=None)
    z = np.array([0.41, 0.59, -np.pi + 0.01])  # 0.02 rad from x's heading, across the wrap
    R = np.diag([2e-4, 3e-4, 1e-3])
    assert ekf.update(z, R)
    H = np.hstack([np.eye(3), np.zeros((3, 2))])
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    y = np.array([0.01, -0.01, 0.02])
    expected = x + K @ y
    expected[2] = wrap_angle(expected[2])
    np.testing.assert_allclose(ekf.x, expected, atol=1e-12)
    ikh = np.eye(5) - K @ H
    np.testing.assert_allclose(ekf.P, ikh @ P @ ikh.T + K @ R @ K.T, atol=1e-15)
    assert -np.pi < ekf.x[2] <= np.pi


def test_gate_rejects_outliers_and_agreeing_sharp_ones_reset():
    x = np.array([0.5, 0.5, 0.0, 0.2, 0.0])
    ekf = QuadrotorEKF(x, P0, INPUT_VAR)
    R = np.diag([1e-4, 1e-4, 1e-4])
    assert ekf.mahalanobis2(np.array([0.5, 0.5, 0.0]), R) == pytest.approx(0.0)
    assert not ekf.update(np.array([10.5, 0.5, 0.0]), np.eye(3))  # rejected but vague: no count
    assert ekf.rejections == 0
    assert ekf.update(np.array([1.0, 0.5, 0.0]), np.eye(3) * 1e3)  # consistent (tiny weight): fused
    assert ekf.x[0] == pytest.approx(0.5, abs=1e-6)
    assert not ekf.update(np.array([np.nan, 0.5, 0.0]), R)  # unusable
    u = np.array([0.0, 0.0, 0.0])
    z = np.array([0.9, 0.5, 0.0])
    for k in range(3):
        ekf.predict(u, DT)
        z = z + [0.2 * DT, 0.0, 0.0]
        fused = ekf.update(z, R)
        assert fused == (k == 2)
    assert ekf.resets == 1 and ekf.rejections == 0
    np.testing.assert_allclose(ekf.x[:3], z)
    np.testing.assert_allclose(ekf.P[:3, :3], R)
    assert np.all(ekf.P[:3, 3:] == 0)


# --- consistency of the prediction ---------------------------------------------------------------


def test_predicted_covariance_matches_monte_carlo():
    """The EKF's pure prediction along the figure-eight's inputs against M = 20000 trajectories of
    the noisy model (start ~ N(truth_0, P0), each step the inputs + N(0, INPUT_VAR)).

    Mean NEES (5 dof) at k = 20, 40, 80 must lie in chi2(5M)/M's 99 % band (4.94, 5.06); each
    covariance entry within 4.5 standard errors sqrt((P_ii P_jj + P_ij^2) / M) of the sample one.
    Measured (seed 7): mean NEES 4.987, 4.999, 4.980, |z| <= 1.84, diagonal ratios sample / P
    0.984-1.008. On the same samples at k = 80 a filter that ignores the yaw-rate noise gives
    mean NEES 8.4, one that assumes half the input variance 9.0, ignoring the tilt noise 146,
    4x the input variance 1.38."""
    truth, u = figure_eight()
    samples = 20000
    rng = np.random.default_rng(7)
    s = rng.multivariate_normal(truth[0], P0, samples)
    clouds = [s]
    for k in range(u.shape[0]):
        s = step(s, u[k] + rng.multivariate_normal(np.zeros(3), INPUT_VAR, samples), DT)
        clouds.append(s)

    def predictions(q):
        ekf = QuadrotorEKF(truth[0], P0, q)
        xs, ps = [ekf.x], [ekf.P]
        for k in range(u.shape[0]):
            ekf.predict(u[k], DT)
            xs.append(ekf.x)
            ps.append(ekf.P)
        return np.array(xs), np.array(ps)

    x, P = predictions(INPUT_VAR)
    np.testing.assert_allclose(x, truth, atol=1e-12)  # the mean is the true path
    lo, hi = _band99(samples)
    iu = np.triu_indices(5)
    for k in (20, 40, 80):
        e = _wrapped(clouds[k] - x[k])
        nees = _nees(e, P[k]).mean()
        assert lo < nees < hi, (k, nees, lo, hi)
        S = np.cov(e.T)
        d = np.diag(P[k])
        z = ((S - P[k]) / np.sqrt((np.outer(d, d) + P[k] ** 2) / samples))[iu]
        assert np.all(np.abs(z) < 4.5), (k, z)
    e = _wrapped(clouds[80] - x[80])
    no_yaw_noise = np.diag([INPUT_VAR[0, 0], INPUT_VAR[1, 1], 0.0])
    assert _nees(e, predictions(no_yaw_noise)[1][80]).mean() > 1.5 * hi
    assert _nees(e, predictions(INPUT_VAR / 2)[1][80]).mean() > 1.5 * hi
    assert _nees(e, predictions(4 * INPUT_VAR)[1][80]).mean() < 2.0


# --- Monte Carlo on the figure-eight --------------------------------------------------------------


def test_ekf_beats_dead_reckoning_and_total_alone():
    """300 runs of the figure-eight among the Table 2 beacons, a fix arriving with probability 0.5
    (~40 usable per run of 80 steps). Measured (seed 0): RMSE dead reckoning 0.169 m, ToTal alone
    0.155 m, EKF 0.0172 m (ratios 0.102, 0.111; seeds 1-5: 0.097-0.103 and 0.098-0.105); the EKF
    fuses 38.5 of 40.2 fixes (the gate rejects the rest, near the beacons' circle). Asserted: both
    ratios < 0.2. The EKF's mean NEES is 6.2 (5 dof; 5.8-6.1 for seeds 1-5): the unscented ToTal
    covariance is optimistic near the circle (per-step mean NEES peaks at 9.0, steps 14-19, 0.03-0.06 m
    inside the circle before the path crosses it at step 21); with far beacons it is consistent
    (next test)."""
    r = monte_carlo(300, seed=0)
    dr, tot, ekf = r.rmse["dead_reckoning"], r.rmse["total"], r.rmse["ekf"]
    assert ekf < 0.2 * dr, r.rmse
    assert ekf < 0.2 * tot, r.rmse
    assert r.errors["ekf"].shape == (300, 80)
    assert 35 < r.arrived < 45 and r.fused > 0.9 * r.arrived
    assert r.ekf_nees.mean() < 7.0
    # The EKF is better at almost every step, not only on average.
    per_step = np.sqrt((r.errors["ekf"] ** 2).mean(axis=0))
    assert np.mean(per_step < np.sqrt((r.errors["dead_reckoning"] ** 2).mean(axis=0))) > 0.9
    assert np.mean(per_step < np.sqrt((r.errors["total"] ** 2).mean(axis=0))) > 0.9


def test_ekf_is_consistent_with_accurate_fixes_and_is_dead_reckoning_without_any():
    """Far beacons (ToTal's covariance accurate): per-step mean NEES over 300 runs in chi2(1500)/300's
    99 % band (4.54, 5.48) at >= 80 % of the steps (the steps' means are correlated) and on average.
    Measured (seed 1): mean 5.10, 80/80 steps in band (seeds 0-5: 5.03-5.19, >= 78/80); RMSE EKF
    0.042 m vs dead reckoning 0.165 m and ToTal alone 0.127 m. Without fixes (arrival 0) the EKF
    is dead reckoning (same errors to 1e-12) and its last-step NEES is in the same band
    (measured 5.05)."""
    lo, hi = _band99(300)
    r = monte_carlo(300, seed=1, beacons=FAR_BEACONS)
    assert np.mean((lo < r.ekf_nees) & (r.ekf_nees < hi)) >= 0.8, r.ekf_nees
    assert lo < r.ekf_nees.mean() < hi
    assert r.rmse["ekf"] < 0.5 * min(r.rmse["dead_reckoning"], r.rmse["total"])
    blind = monte_carlo(300, seed=1, arrival=0.0)
    np.testing.assert_allclose(blind.errors["ekf"], blind.errors["dead_reckoning"], rtol=0, atol=1e-12)
    assert blind.fused == 0 and blind.arrived == 0
    assert lo < blind.ekf_nees[-1] < hi


def test_monte_carlo_is_deterministic_under_a_seed():
    a = monte_carlo(20, seed=5)
    b = monte_carlo(20, seed=5)
    c = monte_carlo(20, seed=6)
    assert a.rmse == b.rmse
    for name in a.errors:
        np.testing.assert_array_equal(a.errors[name], b.errors[name])
    np.testing.assert_array_equal(a.ekf_nees, b.ekf_nees)
    assert a.rmse != c.rmse
    with pytest.raises(ValueError, match="runs"):
        monte_carlo(0)
