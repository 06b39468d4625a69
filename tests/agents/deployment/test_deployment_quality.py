from itertools import combinations

import numpy as np
import pytest

from beaconswarm.agents.deployment import quality as Q
from beaconswarm.agents.localization import bearings_to, total, total_covariance, variance_map

D = 0.25


def brute_force_best(point, beacons, var, bearing_var, d_max):
    """Min over every usable triplet, one triplet at a time through localization.variance_map."""
    usable = [i for i, b in enumerate(beacons) if 0 < np.linalg.norm(b - point) <= d_max]
    best = np.inf
    for t in combinations(usable, 3):
        m = variance_map(beacons[list(t)], np.array([point[0]]), np.array([point[1]]), var, bearing_var).mean[0, 0]
        if np.isfinite(m):
            best = min(best, m)
    return best


def test_best_rule_is_the_min_over_usable_triplets():
    rng = np.random.default_rng(3)
    beacons = rng.random((14, 2)) * 0.6
    pts = rng.random((40, 2)) * 0.6
    got = Q.point_variance(pts, beacons, 0.01, 0.001, D)
    want = np.array([brute_force_best(p, beacons, 0.01, 0.001, D) for p in pts])
    assert np.isfinite(want).sum() >= 20
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_fewer_than_three_usable_beacons_is_uncovered():
    beacons = np.array([[0.0, 0.0], [0.2, 0.0], [0.9, 0.9]])
    assert Q.point_variance(np.array([[0.1, 0.05]]), beacons, 0.01, 0.001, D)[0] == np.inf
    assert Q.placement_quality(np.array([np.inf, 0.05]), 3, 1.0, 0.1, 1.0).covered == 0.5


def test_closest_rule_uses_the_three_nearest():
    beacons = np.array([[0.0, 0.0], [0.2, 0.0], [0.1, 0.18], [0.1, -0.2]])
    p = np.array([[0.1, 0.06]])
    v, tri = Q.point_variance(p, beacons, 0.01, 0.001, D, rule="closest", return_triplet=True)
    assert tri[0].tolist() == [0, 1, 2]
    assert v[0] == pytest.approx(variance_map(beacons[:3], p[:, 0], p[:, 1], 0.01, 0.001).mean[0, 0])
    best = Q.point_variance(p, beacons, 0.01, 0.001, D)
    assert best[0] <= v[0]


def test_incremental_update_equals_recomputation():
    rng = np.random.default_rng(5)
    beacons = rng.random((12, 2))
    cov = Q.as_covariances(rng.uniform(0.005, 0.02, 12), 12)
    pts = rng.random((300, 2))
    v = np.full(len(pts), np.inf)
    for k in range(len(beacons)):
        v = Q.add_beacon_variance(pts, v, beacons[: k + 1], cov[: k + 1], 0.001, D, k)
    np.testing.assert_allclose(v, Q.point_variance(pts, beacons, cov, 0.001, D), rtol=1e-12)


def test_placement_quality_numbers():
    q = Q.placement_quality(np.array([0.01, 0.05, 0.2, 3.0, np.inf]), 5, 2.0, 0.1, 1.0)
    assert q.U == np.inf  # Eq. 30: one uncovered point
    assert Q.placement_quality(np.array([0.01, 3.0]), 2, 1.0, 0.1, 1.0).U == 3.0
    assert q.mean_variance == pytest.approx((0.01 + 0.05 + 0.2 + 1.0 + 1.0) / 5)  # saturated
    assert q.fraction_below == pytest.approx(0.4)
    assert q.density == 2.5


def test_bad_arguments():
    with pytest.raises(ValueError, match="rule"):
        Q.point_variance(np.zeros((1, 2)), np.eye(3, 2), 0.01, 0.001, D, rule="nearest")
    with pytest.raises(ValueError, match="d_max"):
        Q.point_variance(np.zeros((1, 2)), np.eye(3, 2), 0.01, 0.001, 0.0)
    with pytest.raises(ValueError, match="beacon_var"):
        Q.point_variance(np.zeros((1, 2)), np.eye(3, 2), np.ones(2), 0.001, D)


def test_lines_through_beacons_are_not_singular_only_the_circle_is():
    """Erratum to Sec. 4.3.1 / Fig. 26: ToTal's variance is finite on the lines through two
    beacons (a Monte Carlo run agrees with the prediction there); it diverges on the circle."""
    tri = np.array([[0.0, 0.0], [0.25, 0.0], [0.125, 0.2165]])
    rng = np.random.default_rng(0)
    n, s = 100_000, 1e-3
    for point in ([0.125, 0.0], [0.35, 0.0], [0.125, -0.1]):  # on segment, on extension, off
        pose = np.array([point[0], point[1], 0.0])
        a = bearings_to(pose, tri)
        pred = Q.mean_variance(total_covariance(tri, a, s**2, s**2)[:2, :2])
        est = total(tri + rng.normal(0, s, (n, 3, 2)), a + rng.normal(0, s, (n, 3))).position
        emp = 0.5 * np.var(est, axis=0).sum()
        assert np.isfinite(pred) and emp == pytest.approx(pred, rel=0.03)
    centre = np.array([0.125, 0.2165 - 0.25 / np.sqrt(3)])
    on_circle = centre + 0.25 / np.sqrt(3) * np.array([0.0, -1.0])
    near = Q.point_variance(on_circle[None] + [[0, 1e-4]], tri, 0.01, 0.001, D)[0]
    far = Q.point_variance(np.array([[0.125, 0.07]]), tri, 0.01, 0.001, D)[0]
    assert near > 100 * far
