"""Intermittent EKF: pure prediction without observations, NEES consistency with ToTal observations."""

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from beaconswarm.agents.localization import (
    GATE_99,
    IntermittentEKF,
    bearings_to,
    covariance_trigger,
    error_trigger,
    total,
    total_covariance,
    unicycle,
    unicycle_jacobian,
    wrap_angle,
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


# --- the float implementation against filterpy's ExtendedKalmanFilter --------------------------


class _FilterpyReference(ExtendedKalmanFilter):
    """The filter as it was built on filterpy (the reference): same gate, pending fix and resets,
    with F, Q from the public numpy ``unicycle_jacobian`` and filterpy's own predict and update
    (H = I, heading-wrapped residual)."""

    def __init__(self, pose0, P0, q, gate=GATE_99, reset_after=3, reset_precision=4.0):
        super().__init__(dim_x=3, dim_z=3)
        self.x, self.P, self.q = np.array(pose0, float), np.array(P0, float), q
        self.gate, self.reset_after, self.reset_precision = gate, reset_after, reset_precision
        self.rejections = self.resets = 0
        self._u = (0.0, 0.0, 0.0)
        self.pending = None

    def predict_x(self, u=0):
        self.x = unicycle(self.x, *self._u)

    def predict(self, v, omega, dt):
        f, g = unicycle_jacobian(self.x, v, omega, dt)
        self.F, self.Q, self._u = f, g @ self.q @ g.T, (v, omega, dt)
        if self.pending is not None:
            z, r = self.pending
            fz, gz = unicycle_jacobian(z, v, omega, dt)
            self.pending = (unicycle(z, v, omega, dt), fz @ r @ fz.T + gz @ self.q @ gz.T)
        super().predict()

    def update(self, z, R):
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(R))):
            return False
        if self.gate is not None and not _reference_d2(_reference_residual(z, self.x), self.P + R) <= self.gate:
            if self.reset_precision is not None and not R[0, 0] + R[1, 1] <= self.reset_precision * (self.P[0, 0] + self.P[1, 1]):
                return False
            agrees = self.pending is not None and _reference_d2(_reference_residual(z, self.pending[0]), self.pending[1] + R) <= self.gate
            self.rejections = self.rejections + 1 if agrees else 1
            self.pending = (z.copy(), R.copy())
            if self.reset_after is None or self.rejections < self.reset_after:
                return False
            self.x, self.P = z.copy(), R.copy()
            self.x[2] = wrap_angle(self.x[2])
            self.rejections, self.pending = 0, None
            self.resets += 1
            return True
        self.rejections, self.pending = 0, None
        try:
            super().update(z, HJacobian=lambda x: np.eye(3), Hx=lambda x: x, R=R, residual=_reference_residual)
        except np.linalg.LinAlgError:
            return False
        self.x[2] = wrap_angle(self.x[2])
        return True


def _reference_residual(a, b):
    d = a - b
    d[2] = wrap_angle(d[2])
    return d


def _reference_d2(y, S):
    try:
        d2 = float(y @ np.linalg.solve(S, y))
    except np.linalg.LinAlgError:
        return float("inf")
    return d2 if np.isfinite(d2) and d2 >= 0.0 else float("inf")


def _random_cov(rng, scale):
    """A random SPD (3, 3) covariance with standard deviations around ``scale`` and correlations."""
    a = rng.normal(size=(3, 3)) * scale * rng.uniform(0.3, 3.0, 3)
    return a @ a.T + np.diag(rng.uniform(0.1, 1.0, 3) * scale ** 2)


@pytest.mark.parametrize("seed, q, kwargs", [
    (0, np.diag([0.01, 0.002]), {}),
    (1, np.array([[0.01, 0.003], [0.003, 0.004]]), {"reset_after": 2, "reset_precision": None}),
    (2, 0.01, {"gate": None}),
    (3, np.diag([0.02, 0.0]), {"reset_after": None}),
])
def test_agrees_with_filterpy_step_by_step(seed, q, kwargs):
    """A few hundred random predictions and observations (fused, gated out, vague, unusable, and
    runs of agreeing outliers that reset the filter) give filterpy's state to 1e-10 and the same
    decisions."""
    rng = np.random.default_rng(seed)
    pose0, p0 = np.array([0.5, -0.3, 3.0]), np.diag([1e-4, 2e-4, 5e-4])
    fast = IntermittentEKF(pose0, p0, q, **kwargs)
    ref = _FilterpyReference(pose0, p0, fast.odometry_var, **kwargs)
    truth, slip = pose0.copy(), np.zeros(3)
    outcomes = {"fused": 0, "rejected": 0, "reset": 0}
    for k in range(400):
        v, omega, dt = rng.uniform(-0.2, 1.0), rng.uniform(-3.0, 3.0), rng.choice([0.1, 0.05, 0.2])
        truth = unicycle(truth, v, omega, dt)
        fast.predict(v, omega, dt)
        ref.predict(v, omega, dt)
        if k % 60 == 30:  # wheel slip: the filter is confidently wrong for a while
            slip = np.array([*rng.uniform(-0.4, 0.4, 2), 0.0])
        elif k % 60 == 45:
            slip = np.zeros(3)
        if rng.random() < 0.6:
            kind = rng.random()
            scale = 0.05 if kind < 0.1 else 0.01  # some vague fixes
            R = _random_cov(rng, scale)
            z = truth + slip + rng.multivariate_normal(np.zeros(3), R)
            if kind > 0.97:
                z = z + np.array([*rng.uniform(-1.0, 1.0, 2), 0.0])  # a lone outlier
            z[2] += 2 * np.pi * rng.integers(-1, 2)  # headings are compared modulo 2 pi
            if kind < 0.02:
                (z if kind < 0.01 else R)[0] = np.nan  # an unusable fix
            resets = ref.resets
            got, want = fast.update(z, R), ref.update(z.copy(), R.copy())
            assert got == want, k
            outcomes["reset" if ref.resets > resets else "fused" if want else "rejected"] += 1
        assert fast.x.shape == (3,) and fast.x.dtype == np.float64 and fast.P.shape == (3, 3)
        scale = np.abs(ref.P).max()
        np.testing.assert_allclose(fast.x, ref.x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(fast.P, ref.P, rtol=1e-10, atol=1e-10 * scale)
        assert (fast.rejections, fast.resets) == (ref.rejections, ref.resets), k
        if k % 7 == 0:
            np.testing.assert_allclose(fast.F, ref.F, rtol=1e-12, atol=0)
            np.testing.assert_allclose(fast.Q, ref.Q, rtol=1e-12, atol=1e-12 * np.abs(ref.Q).max())
    assert outcomes["fused"] > 50
    if kwargs.get("gate", GATE_99) is not None:
        assert outcomes["rejected"] > 10
        if kwargs.get("reset_after", 3) is not None:
            assert outcomes["reset"] >= 1, outcomes


def test_mahalanobis_matches_numpy_and_singular_is_inf():
    rng = np.random.default_rng(3)
    ekf = IntermittentEKF(np.array([0.0, 0.0, 3.1]), _random_cov(rng, 0.01), 0.01)
    for _ in range(50):
        z, R = rng.normal(0.0, 0.05, 3) + np.array([0.0, 0.0, -3.1]), _random_cov(rng, 0.01)
        assert ekf.mahalanobis2(z, R) == pytest.approx(_reference_d2(_reference_residual(z, ekf.x), ekf.P + R), rel=1e-11)
    singular = np.zeros((3, 3))
    ekf = IntermittentEKF(np.zeros(3), singular, 0.01, gate=None)
    assert ekf.mahalanobis2(np.ones(3), singular) == float("inf")
    assert not ekf.update(np.ones(3), singular)  # singular P + R: not fused, state unchanged
    np.testing.assert_array_equal(ekf.x, np.zeros(3))
    assert ekf.mahalanobis2(np.ones(3), np.full((3, 3), np.nan)) == float("inf")


def test_accepts_lists_and_other_dtypes_like_before():
    ekf = IntermittentEKF([0.0, 0.0, 0.0], np.eye(3, dtype=int), 0.01)
    ekf.predict(np.float64(0.5), np.int64(1), 0.1)
    assert ekf.update([0.05, 0.0, 0.05], (np.eye(3) * 1e-2).tolist())
    assert isinstance(ekf.x, np.ndarray) and ekf.x.shape == (3,) and ekf.x.dtype == np.float64
    with pytest.raises(ValueError, match="z"):
        ekf.update(np.zeros(2), np.eye(3))
