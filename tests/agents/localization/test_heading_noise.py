"""Heading noise in odometry (issue 16): the EKF with a non-zero turn-rate variance.

The parameter is ``agents.localization.params.ODOMETRY_TURN_VAR`` ((rad/s)^2, the variance of
the measured omega; 0 in the thesis, which models speed noise only). It reaches the filter as the
second diagonal entry of :class:`IntermittentEKF`'s ``odometry_var`` (``Robot.turn_noise`` in a
scenario, whose default it is). Here it is ``TURN_VAR`` = 0.01 (rad/s)^2: sigma_omega = 0.1 rad/s,
so the heading takes a random walk of 0.01 rad per 0.1 s step.

Each Monte Carlo band below is stated with the sample size that justifies it; the numbers
measured with the seeds used are in the docstrings.
"""

import numpy as np
import pytest
from scipy.stats import chi2

from beaconswarm.agents.localization import (
    IntermittentEKF,
    bearings_to,
    dead_reckoning,
    total,
    total_covariance_unscented,
    unicycle,
)
from beaconswarm.agents.localization import params

DT = params.DT
SPEED_VAR = params.ODOMETRY_SPEED_VAR
TURN_VAR = 0.01  # (rad/s)^2
P0 = np.diag([1e-4, 1e-4, 1e-4])  # initial covariance (m^2, m^2, rad^2): invertible, so NEES exists


def _paths() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Commanded (v, omega), 30 steps each: straight at 0.8 m/s, and the thesis's typical trajectory
    (10 straight steps, then 20 turning 0.25 rad per step)."""
    return {"straight": (np.full(30, params.STRAIGHT_SPEED), np.zeros(30)), "turning": params.typical_trajectory(DT)}


def _wrapped(e: np.ndarray) -> np.ndarray:
    e = np.array(e, dtype=float)
    e[..., 2] = np.angle(np.exp(1j * e[..., 2]))
    return e


def _nees(e: np.ndarray, P: np.ndarray) -> np.ndarray:
    """e^T P^-1 e for errors e (..., 3) and covariance(s) P (..., 3, 3)."""
    return np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])


def _band99(n: int, dof: int = 3) -> tuple[float, float]:
    """Two-sided 99 % band of the mean of n independent chi2(dof) NEES values: chi2(dof n) / n."""
    lo, hi = chi2.ppf([0.005, 0.995], dof * n) / n
    return float(lo), float(hi)


def _predictions(v, omega, turn_var: float, p0=P0) -> tuple[np.ndarray, np.ndarray]:
    """The EKF's pure predictions (no observation) from pose 0 along (v, omega): x (T+1, 3), P (T+1, 3, 3)."""
    ekf = IntermittentEKF(np.zeros(3), p0, np.diag([SPEED_VAR, turn_var]))
    xs, ps = [ekf.x], [ekf.P]
    for vk, wk in zip(v, omega):
        ekf.predict(vk, wk, DT)
        xs.append(ekf.x)
        ps.append(ekf.P)
    return np.array(xs), np.array(ps)


def _noisy_motion(rng, v, omega, samples: int, turn_var: float = TURN_VAR, p0=P0) -> np.ndarray:
    """Monte Carlo trajectories (T+1, samples, 3) of the noisy odometry model: start ~ N(0, p0), each
    step the unicycle driven by v + N(0, SPEED_VAR) and omega + N(0, turn_var)."""
    pose = rng.multivariate_normal(np.zeros(3), p0, samples)
    out = [pose]
    for vk, wk in zip(v, omega):
        pose = unicycle(pose, vk + rng.normal(0.0, np.sqrt(SPEED_VAR), samples),
                        wk + rng.normal(0.0, np.sqrt(turn_var), samples), DT)
        out.append(pose)
    return np.array(out)


# --- 1. predicted covariance vs Monte Carlo ------------------------------------------------------


@pytest.mark.parametrize("path", ["straight", "turning"])
def test_predicted_covariance_matches_monte_carlo(path):
    """P(k) of k pure predictions against the covariance of M = 20000 noisy trajectories.

    Tolerance per entry: for Gaussian samples the sample covariance S_ij has standard error
    sqrt((P_ii P_jj + P_ij^2) / M) (0.7-1 % of sqrt(P_ii P_jj) here); every entry must lie within
    4.5 of them (the linearization's own bias, measured with M = 400000, is <= 0.005 sqrt(P_ii P_jj),
    i.e. <= 0.7 standard errors). Mean NEES must lie in chi2(3M)/M's 99 % band (3 +- 0.045).
    Measured (seed 1): |z| <= 2.4 over the 18 entries checked per path, diagonal ratios S/P
    0.977-1.011; mean NEES at k = 10, 20, 30: 2.984, 2.994, 3.001 straight, 2.984, 3.005, 2.999
    turning. On the same samples a filter that ignores the heading noise (turn variance 0) gives
    mean NEES 92 / 35 at k = 30, one that assumes 4x the variance 1.53 / 1.59.
    """
    v, omega = _paths()[path]
    samples = 20000
    truth = _noisy_motion(np.random.default_rng(1), v, omega, samples)
    x, P = _predictions(v, omega, TURN_VAR)
    np.testing.assert_array_equal(x[-1], dead_reckoning(np.zeros(3), v, omega, DT)[-1])  # the mean is the nominal path
    lo, hi = _band99(samples)
    iu = np.triu_indices(3)
    for k in (10, 20, 30):
        e = _wrapped(truth[k] - x[k])
        S = np.cov(e.T)
        d = np.diag(P[k])
        se = np.sqrt((np.outer(d, d) + P[k] ** 2) / samples)
        z = ((S - P[k]) / se)[iu]
        assert np.all(np.abs(z) < 4.5), (k, z)
        assert lo < _nees(e, P[k]).mean() < hi, (k, _nees(e, P[k]).mean(), lo, hi)
    # The check has teeth: the wrong heading-noise level is rejected on the same samples.
    e = _wrapped(truth[30] - x[30])
    assert _nees(e, _predictions(v, omega, 0.0)[1][30]).mean() > 3 * hi
    assert _nees(e, _predictions(v, omega, 4 * TURN_VAR)[1][30]).mean() < 2.0


@pytest.mark.parametrize("path", ["straight", "turning"])
def test_dead_reckoning_filter_is_consistent_with_heading_noise(path):
    """A robot's view: the truth follows the commands, the filter is fed noisy measured (v, omega)
    and so follows the dead-reckoned path (its own P per run). Over M = 2000 runs the mean NEES at
    steps 10, 20, 30 must lie in the 99 % band of chi2(3M)/M (2.86, 3.14). Measured (seed 2):
    3.025, 3.000, 2.971 straight, 3.025, 2.982, 3.045 turning; the filter's mean is dead reckoning's
    (to the bit here); ignoring the heading noise: mean NEES 91 / 36 at k = 30."""
    v, omega = _paths()[path]
    runs = 2000
    rng = np.random.default_rng(2)
    truth = dead_reckoning(np.zeros(3), v, omega, DT)
    x0 = rng.multivariate_normal(np.zeros(3), P0, runs)
    v_meas = v + rng.normal(0.0, np.sqrt(SPEED_VAR), (runs, v.size))
    omega_meas = omega + rng.normal(0.0, np.sqrt(TURN_VAR), (runs, v.size))
    dr = dead_reckoning(x0, v_meas, omega_meas, DT)
    checks = (10, 20, 30)
    nees = np.empty((runs, len(checks)))
    nees_ignoring = np.empty(runs)
    for r in range(runs):
        ekf = IntermittentEKF(x0[r], P0, np.diag([SPEED_VAR, TURN_VAR]))
        blind = IntermittentEKF(x0[r], P0, np.diag([SPEED_VAR, 0.0]))
        for k in range(v.size):
            ekf.predict(v_meas[r, k], omega_meas[r, k], DT)
            blind.predict(v_meas[r, k], omega_meas[r, k], DT)
            if k + 1 in checks:
                nees[r, checks.index(k + 1)] = _nees(_wrapped(truth[k + 1] - ekf.x), ekf.P)
        np.testing.assert_allclose(ekf.x, dr[r, -1], rtol=0, atol=1e-12)
        nees_ignoring[r] = _nees(_wrapped(truth[-1] - blind.x), blind.P)
    lo, hi = _band99(runs)
    means = nees.mean(axis=0)
    assert np.all((lo < means) & (means < hi)), (means, lo, hi)
    assert nees_ignoring.mean() > 3 * hi


# --- 2. growth: heading random walk makes the cross-track variance cubic -------------------------


def test_cross_track_variance_grows_with_the_cube_of_distance():
    """Straight along x at speed v from heading 0 (P0 diagonal). Linearized, with delta_j the heading
    noise of step j (variance q = sigma_omega^2 dt^2) and the midpoint rule, y_k = v dt (k theta_0 +
    sum_j delta_j (k - j - 1/2)), so

        P_yy(k) = P0_yy + (k v dt)^2 P0_tt + (v dt)^2 q (k^3/3 - k/12),
        P_yt(k) = k v dt P0_tt + v dt q k^2 / 2,   P_tt(k) = P0_tt + k q,   P_xx(k) = P0_xx + k dt^2 sigma_v^2,

    i.e. the heading noise adds sigma_omega^2 dt s^3 / (3 v) (1 - 1/(4k^2)) at distance s = k v dt:
    cubic in s, against the quadratic growth (k v dt)^2 P0_tt of the initial heading error alone.
    The EKF's P must equal these to rounding for k = 1..100 (8 m), and M = 50000 noisy trajectories
    must match P_yy within 4.5 standard errors of a sample variance (sqrt(2/M) = 0.63 % relative)
    plus 1 % for the linearization (sin theta ~ theta: measured with M = 400000, the true variance
    is 0.6-0.8 % below the linear one at k = 25-100 with heading noise, 0.1 % without).
    Measured: P_yy(30) = 0.00643 with heading noise vs 0.00068 without (ratio 9.52);
    P_yy(100) = 0.2198 vs 0.0065 (33.8); Monte Carlo / analytic P_yy at k = 25, 50, 100 (seed 3):
    0.996, 0.995, 0.995 with heading noise, 1.005, 1.006, 1.007 without (tolerance +-0.038).
    """
    steps, v = 100, params.STRAIGHT_SPEED
    vs, omegas = np.full(steps, v), np.zeros(steps)
    _, P = _predictions(vs, omegas, TURN_VAR)
    _, P_0 = _predictions(vs, omegas, 0.0)
    k = np.arange(steps + 1)
    q = TURN_VAR * DT ** 2
    a = v * DT
    heading_part = a * a * q * (k ** 3 / 3 - k / 12)
    np.testing.assert_allclose(P[:, 1, 1], P0[1, 1] + (k * a) ** 2 * P0[2, 2] + heading_part, rtol=1e-10)
    np.testing.assert_allclose(P[:, 1, 2], k * a * P0[2, 2] + a * q * k ** 2 / 2, rtol=1e-10, atol=1e-18)
    np.testing.assert_allclose(P[:, 2, 2], P0[2, 2] + k * q, rtol=1e-12)
    np.testing.assert_allclose(P[:, 0, 0], P0[0, 0] + k * DT ** 2 * SPEED_VAR, rtol=1e-12)
    np.testing.assert_allclose(P_0[:, 1, 1], P0[1, 1] + (k * a) ** 2 * P0[2, 2], rtol=1e-12)
    # ... in distance: sigma_omega^2 dt s^3 / (3 v) (1 - 1/(4 k^2))
    s = k[1:] * a
    np.testing.assert_allclose((P - P_0)[1:, 1, 1], TURN_VAR * DT * s ** 3 / (3 * v) * (1 - 1 / (4 * k[1:] ** 2)), rtol=1e-10)
    # log-log slopes between 4 m and 8 m: 3 for the heading noise's part, 2 without it
    slope = np.log((P - P_0)[100, 1, 1] / (P - P_0)[50, 1, 1]) / np.log(2)
    slope_0 = np.log((P_0[100, 1, 1] - P0[1, 1]) / (P_0[50, 1, 1] - P0[1, 1])) / np.log(2)
    assert slope == pytest.approx(3.0 + np.log2((1 - 1 / 40000) / (1 - 1 / 10000)), abs=1e-12)  # 3.0001
    assert slope_0 == pytest.approx(2.0, abs=1e-12)
    # heading noise makes the position uncertainty grow faster, at every step
    assert np.all(np.diff(P[:, 1, 1] - P_0[:, 1, 1]) > 0)
    assert np.all(np.trace(P[1:, :2, :2], axis1=1, axis2=2) > np.trace(P_0[1:, :2, :2], axis1=1, axis2=2))
    assert P[30, 1, 1] / P_0[30, 1, 1] == pytest.approx(9.5, rel=0.01)
    # and the noisy model's trajectories agree with both analytic laws
    samples = 50000
    rng = np.random.default_rng(3)
    noisy = _noisy_motion(rng, vs, omegas, samples)
    quiet = _noisy_motion(rng, vs, omegas, samples, turn_var=0.0)
    tol = 4.5 * np.sqrt(2 / (samples - 1)) + 0.01
    for kk in (25, 50, 100):
        assert np.var(noisy[kk, :, 1], ddof=1) / P[kk, 1, 1] == pytest.approx(1.0, abs=tol)
        assert np.var(quiet[kk, :, 1], ddof=1) / P_0[kk, 1, 1] == pytest.approx(1.0, abs=tol)


# --- 3. intermittent ToTal observations ------------------------------------------------------------


def _simulate(rng, beacons, truth_turn_var: float, filter_turn_vars, runs: int = 300, arrival: float = 0.3):
    """``runs`` Monte Carlo runs of the typical trajectory, as ``experiment.simulate_run`` without the
    wheel slip (unmodelled) and with the heading noise: odometry v + N(0, SPEED_VAR), omega +
    N(0, truth_turn_var); each step a ToTal fix (bearing noise BEARING_VAR, unscented covariance,
    as the experiment) arrives with probability ``arrival`` (Sinopoli et al.'s gamma_k) and is fed to
    one gated EKF per turn variance in ``filter_turn_vars``.

    Returns (NEES (filters, runs, T), squared position errors (filters, runs, T), dead reckoning's
    squared position errors (runs, T)).
    """
    v, omega = params.typical_trajectory(DT)
    steps = v.size
    truth = dead_reckoning(np.zeros(3), v, omega, DT)
    b = np.broadcast_to(beacons, (steps, 3, 2))
    nees = np.empty((len(filter_turn_vars), runs, steps))
    sq = np.empty_like(nees)
    sq_dr = np.empty((runs, steps))
    for r in range(runs):
        x0 = rng.multivariate_normal(np.zeros(3), P0)
        v_meas = v + rng.normal(0.0, np.sqrt(SPEED_VAR), steps)
        omega_meas = omega + rng.normal(0.0, np.sqrt(truth_turn_var), steps)
        bearings = bearings_to(truth[1:], beacons) + rng.normal(0.0, np.sqrt(params.BEARING_VAR), (steps, 3))
        tri = total(b, bearings)
        z = np.concatenate([tri.position, tri.heading[:, None]], axis=1)
        R = total_covariance_unscented(b, bearings, 0.0, params.BEARING_VAR)
        usable = (rng.random(steps) < arrival) & tri.valid & np.all(np.isfinite(R), axis=(1, 2))
        dr = dead_reckoning(x0, v_meas, omega_meas, DT)
        sq_dr[r] = np.sum((dr[1:, :2] - truth[1:, :2]) ** 2, axis=1)
        for f, turn_var in enumerate(filter_turn_vars):
            ekf = IntermittentEKF(x0, P0, np.diag([SPEED_VAR, turn_var]))
            for k in range(steps):
                ekf.predict(v_meas[k], omega_meas[k], DT)
                if usable[k]:
                    ekf.update(z[k], R[k])
                e = _wrapped(truth[k + 1] - ekf.x)
                nees[f, r, k] = _nees(e, ekf.P)
                sq[f, r, k] = e[0] ** 2 + e[1] ** 2
    return nees, sq, sq_dr


def test_intermittent_total_fixes_keep_the_heading_noise_filter_consistent():
    """Beacons far around the path (those of test_ekf.py: ToTal's covariance is accurate there),
    300 runs, a fix with probability 0.3 per step (~9 fused per run). Bands: each step's mean NEES
    in chi2(3N)/N's 99 % band (2.65, 3.38) for >= 80 % of the 30 steps (the steps' means are
    correlated, so out-of-band steps come in runs: 26/30 in band with seed 11), and the mean over
    steps in the same band (an average of correlated means spreads no more than one of them).
    Measured (seed 4): mean NEES 3.12, steps in band 30/30 (seeds 6-11: 2.91-3.09, 26-30/30); a
    filter assuming half the turn variance gives 3.76 (1/30 in band), twice it 2.72 (20/30): both
    fail. Position RMSE EKF 0.035 m vs dead reckoning 0.049 m (ratio 0.71; seeds 6-11:
    0.68-0.72), at the last step 0.041 vs 0.063 m. The filter ignoring the heading noise: mean
    NEES 27."""
    beacons = np.array([[-1.0, 2.0], [3.0, 2.5], [1.0, -2.0]])
    runs = 300
    nees, sq, sq_dr = _simulate(np.random.default_rng(4), beacons, TURN_VAR, (TURN_VAR, 0.0), runs)
    lo, hi = _band99(runs)
    per_step = nees[0].mean(axis=0)
    assert np.mean((lo < per_step) & (per_step < hi)) >= 0.8, per_step
    assert lo < per_step.mean() < hi
    assert nees[1].mean() > 3 * hi  # the check has teeth: ignoring the heading noise fails it
    rmse_ekf, rmse_dr = np.sqrt(sq[0].mean()), np.sqrt(sq_dr.mean())
    assert rmse_ekf < 0.8 * rmse_dr, (rmse_ekf, rmse_dr)
    assert np.sqrt(sq[0, :, -1].mean()) < 0.8 * np.sqrt(sq_dr[:, -1].mean())


def test_thesis_scenario_with_heading_noise_beats_dead_reckoning():
    """Table 2 beacons (the experiment's), same setup. The typical trajectory crosses the beacons'
    circle near step 21, where the ToTal covariance (even the unscented one) is somewhat
    optimistic: the mean NEES rises to ~4.2 around steps 22-24 without heading noise and ~4.8
    with it (a larger P gives those fixes more weight), and to ~3.4-3.6 near steps 7-10 (0.07 m
    from the circle). So the consistency claim here is relative: with heading noise (in the
    odometry and in the filter) the mean NEES over steps is < 3.6 and at most 10 % above the
    same seed's run without heading noise (every other random draw the same), and a filter that
    ignores it is far off. Measured (seed 5): mean NEES 3.38 with heading noise, 3.28 without
    (ratio 1.03; seeds 6-11: 3.09-3.31 vs 3.10-3.18, ratio <= 1.064), 24 ignoring it; RMSE EKF
    0.028 m vs dead reckoning 0.050 m (ratio 0.55; seeds 6-11: 0.54-0.58)."""
    beacons = params.beacons_table2()
    runs = 300
    nees, sq, sq_dr = _simulate(np.random.default_rng(5), beacons, TURN_VAR, (TURN_VAR, 0.0), runs)
    nees_0, _, _ = _simulate(np.random.default_rng(5), beacons, 0.0, (0.0,), runs)
    _, hi = _band99(runs)
    assert nees[0].mean() < 1.1 * nees_0[0].mean(), (nees[0].mean(), nees_0[0].mean())
    assert nees[0].mean() < 3.6
    assert nees[1].mean() > 3 * hi
    rmse_ekf, rmse_dr = np.sqrt(sq[0].mean()), np.sqrt(sq_dr.mean())
    assert rmse_ekf < 0.7 * rmse_dr, (rmse_ekf, rmse_dr)
