"""Consistency near the beacons' circle: the unscented ToTal covariance and the EKF's reset guard."""

import numpy as np
import pytest
from scipy.stats import chi2

from beaconswarm.agents.localization import (
    IntermittentEKF,
    bearings_to,
    total,
    total_covariance,
    total_covariance_unscented,
)
from beaconswarm.agents.localization.params import BEARING_VAR, ODOMETRY_SPEED_VAR, beacons_table1, beacons_table2

BEACONS = beacons_table2()


def _circumcircle(b):
    (ax, ay), (bx, by), (cx, cy) = b
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax * ax + ay * ay) * (by - cy) + (bx * bx + by * by) * (cy - ay) + (cx * cx + cy * cy) * (ay - by)) / d
    uy = ((ax * ax + ay * ay) * (cx - bx) + (bx * bx + by * by) * (ax - cx) + (cx * cx + cy * cy) * (bx - ax)) / d
    return np.array([ux, uy]), float(np.hypot(ax - ux, ay - uy))


CENTRE, RADIUS = _circumcircle(BEACONS)


def test_circumcircle_of_table2():
    np.testing.assert_allclose(np.linalg.norm(BEACONS - CENTRE, axis=1), RADIUS, rtol=1e-12)
    assert RADIUS == pytest.approx(0.43333333333, rel=1e-9)


@pytest.mark.parametrize("beacon_var", [0.0, 1e-8, np.array([1e-6, 0.0, 4e-6]), np.array([1e-6, 0.0, 4e-6])[:, None, None] * np.diag([1.0, 0.5])],
                         ids=["none", "iso", "per-beacon", "full"])
@pytest.mark.parametrize("point", [(0.45, 0.4), (0.15, 0.2), (0.8, 0.9)])
def test_unscented_equals_first_order_in_the_linear_regime(point, beacon_var):
    b = beacons_table1()
    bearings = bearings_to(np.array([*point, 0.3]), b)
    first = total_covariance(b, bearings, beacon_var, 1e-6)
    ut = total_covariance_unscented(b, bearings, beacon_var, 1e-6)
    # Equal for a linear map; the sigma points (sqrt(3) sigma away) see curvature of relative size ~1e-5 here.
    np.testing.assert_allclose(ut, first, rtol=1e-4, atol=1e-4 * np.abs(first).max())


def test_unscented_is_vectorized_and_nan_where_total_is_invalid():
    bearings = bearings_to(np.array([[0.5, 0.5, 0.0], [0.2, 0.3, 1.0]]), np.broadcast_to(BEACONS, (2, 3, 2)))
    cov = total_covariance_unscented(BEACONS, bearings, 0.0, BEARING_VAR)
    assert cov.shape == (2, 3, 3)
    for k in range(2):
        np.testing.assert_allclose(cov[k], total_covariance_unscented(BEACONS, bearings[k], 0.0, BEARING_VAR))
    np.testing.assert_allclose(cov, np.swapaxes(cov, -1, -2))
    on_circle = np.array([*(CENTRE + RADIUS * np.array([np.cos(2.0), np.sin(2.0)])), 0.0])
    assert np.all(np.isnan(total_covariance_unscented(BEACONS, bearings_to(on_circle, BEACONS), 0.0, BEARING_VAR)))


def _nees_near_circle(cov_fn, frac: float, n: int, seed: int) -> np.ndarray:
    """2-D position NEES of ToTal at points frac * R from the Table 2 circle (either side, any angle, any heading)."""
    rng = np.random.default_rng(seed)
    ang = rng.uniform(-np.pi, np.pi, n)
    side = rng.choice([-1.0, 1.0], n)
    pos = CENTRE + (RADIUS * (1.0 + side * frac))[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    pose = np.concatenate([pos, rng.uniform(-np.pi, np.pi, (n, 1))], axis=1)
    b = np.broadcast_to(BEACONS, (n, 3, 2))
    bearings = bearings_to(pose, b) + rng.normal(0.0, np.sqrt(BEARING_VAR), (n, 3))
    tri = total(b, bearings)
    cov = cov_fn(b, bearings, 0.0, BEARING_VAR)
    ok = tri.valid & np.all(np.isfinite(cov), axis=(1, 2))
    assert ok.mean() > 0.99
    e = tri.position[ok] - pos[ok]
    return np.einsum("ki,ki->k", e, np.linalg.solve(cov[ok, :2, :2], e[..., None])[..., 0])


@pytest.mark.parametrize("frac, first_order_median_above", [(0.1, 2.5), (0.01, 500.0)])
def test_nees_near_the_circle_before_and_after(frac, first_order_median_above):
    """A consistent 2-D covariance has NEES ~ chi2(2): median 1.39, mean 2.

    Measured (4000 points, seed 5): first order median 4.07 at 0.1 R, 1695 at 0.01 R (37 % and
    82 % beyond chi2(2)'s 99.9 % point); unscented median 0.94 at 0.1 R, 2.24 at 0.01 R (4.4 % and
    5.7 % beyond it). Table 2 beacons, sigma_A^2 = 0.001 rad^2.
    """
    before = _nees_near_circle(total_covariance, frac, 4000, seed=5)
    after = _nees_near_circle(total_covariance_unscented, frac, 4000, seed=5)
    assert np.median(before) > first_order_median_above
    assert 0.6 < np.median(after) < 3.0
    # and the tail: beyond chi2(2)'s 99.9 % point, first order has 30-80 %, unscented < 10 %
    q = chi2.ppf(0.999, 2)
    assert np.mean(after > q) < 0.10 < np.mean(before > q)


def _stationary_near_circle(rng, cov_fn, reset_precision, frac=0.01, steps=10):
    """A filter at the truth (std 0.02 m, the trigger threshold) fed ToTal fixes taken 0.01 R from
    the circle for ``steps`` steps; returns (final position error, resets)."""
    ang = rng.uniform(-np.pi, np.pi)
    side = rng.choice([-1.0, 1.0])
    truth = np.array([*(CENTRE + RADIUS * (1 + side * frac) * np.array([np.cos(ang), np.sin(ang)])), rng.uniform(-np.pi, np.pi)])
    ekf = IntermittentEKF(truth, np.diag([2e-4, 2e-4, 1e-4]), np.diag([ODOMETRY_SPEED_VAR, 0.0]), reset_precision=reset_precision)
    for _ in range(steps):
        ekf.predict(0.0, 0.0, 0.1)
        bearings = bearings_to(truth, BEACONS) + rng.normal(0.0, np.sqrt(BEARING_VAR), 3)
        tri = total(BEACONS, bearings)
        r = cov_fn(BEACONS, bearings, 0.0, BEARING_VAR)
        if tri.valid and np.all(np.isfinite(r)):
            ekf.update(np.array([*tri.position, tri.heading]), r)
    return float(np.hypot(*(ekf.x[:2] - truth[:2]))), ekf.resets


def test_near_circle_fixes_no_longer_reset_the_filter():
    """Problem 2. Before (first-order R, any rejection counts): measured 146 / 300 sequences reset
    onto an outlier, errors up to 0.96 m. After (unscented R, sharp rejections only): 0 resets."""
    rng = np.random.default_rng(3)
    old = [_stationary_near_circle(rng, total_covariance, None) for _ in range(300)]
    rng = np.random.default_rng(3)
    new = [_stationary_near_circle(rng, total_covariance_unscented, 4.0) for _ in range(300)]
    assert sum(r > 0 for _, r in old) > 100 and max(e for e, _ in old) > 0.5
    assert sum(r > 0 for _, r in new) == 0
    assert max(e for e, _ in new) < 0.15


def test_a_lost_filter_still_resets_on_sharp_fixes():
    """After an unmodelled jump (slip) of 0.2 m the filter is confidently wrong; sharp fixes from
    good geometry (the circle's centre) must still re-initialize it within reset_after steps."""
    rng = np.random.default_rng(11)
    recovered = 0
    for _ in range(100):
        truth = np.array([CENTRE[0], CENTRE[1], 0.4])
        ekf = IntermittentEKF(truth + np.array([0.2, 0.0, 0.0]), np.diag([2e-4, 2e-4, 1e-4]), np.diag([ODOMETRY_SPEED_VAR, 0.0]))
        for _ in range(4):
            ekf.predict(0.0, 0.0, 0.1)
            bearings = bearings_to(truth, BEACONS) + rng.normal(0.0, np.sqrt(BEARING_VAR), 3)
            tri = total(BEACONS, bearings)
            ekf.update(np.array([*tri.position, tri.heading]), total_covariance_unscented(BEACONS, bearings, 0.0, BEARING_VAR))
        recovered += ekf.resets >= 1 and np.hypot(*(ekf.x[:2] - truth[:2])) < 0.05
    assert recovered >= 95


def test_vague_rejections_do_not_break_a_chain_of_sharp_ones():
    ekf = IntermittentEKF(np.zeros(3), np.eye(3) * 1e-4, 0.01, reset_after=3)
    far, r = np.array([0.3, 0.0, 0.0]), np.eye(3) * 1e-4
    assert not ekf.update(far, r) and not ekf.update(far, r)
    assert not ekf.update(np.array([-2.0, 1.0, 0.0]), np.eye(3) * 0.05)  # vague outlier: ignored
    assert ekf.rejections == 2
    assert ekf.update(far, r) and ekf.resets == 1


def test_non_finite_fixes_are_ignored():
    ekf = IntermittentEKF(np.zeros(3), np.eye(3) * 1e-4, 0.01)
    x = ekf.x.copy()
    assert not ekf.update(np.array([np.nan, 0.0, 0.0]), np.eye(3) * 1e-4)
    assert not ekf.update(np.zeros(3), np.full((3, 3), np.inf))
    np.testing.assert_array_equal(ekf.x, x)
    with pytest.raises(ValueError, match="reset_precision"):
        IntermittentEKF(np.zeros(3), np.eye(3), 0.01, reset_precision=0.0)
