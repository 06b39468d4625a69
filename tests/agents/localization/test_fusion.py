"""More than three beacons: best triplet, fused and least-squares estimates against Monte Carlo."""

import numpy as np
import pytest

from beaconswarm.agents.localization import METHODS, bearings_to, localize, total, total_covariance, triplets


def test_triplets_enumerates_all_combinations():
    assert triplets(5).shape == (10, 3)
    assert len({tuple(t) for t in triplets(6)}) == 20


def test_best_triplet_has_the_smallest_predicted_variance():
    rng = np.random.default_rng(5)
    beacons = rng.uniform(0, 1, (5, 2))
    pose = np.array([0.4, 0.55, 0.2])
    bearings = bearings_to(pose, beacons)
    est = localize(beacons, bearings, 1e-6, 1e-6, "best")
    idx = triplets(5)
    cov = total_covariance(beacons[idx], bearings[idx], 1e-6, 1e-6)
    score = cov[:, 0, 0] + cov[:, 1, 1]
    assert est.triplet == tuple(idx[np.nanargmin(score)])
    np.testing.assert_allclose(est.pose, pose, atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_exact_without_noise(method):
    rng = np.random.default_rng(9)
    beacons = rng.uniform(0, 1, (6, 2))
    pose = np.array([0.5, 0.45, -0.4])
    est = localize(beacons, bearings_to(pose, beacons), 0.0, 1e-6, method)
    assert est.valid
    np.testing.assert_allclose(est.pose, pose, atol=1e-8)


def test_least_squares_covariance_matches_monte_carlo_and_beats_one_triplet():
    rng = np.random.default_rng(11)
    beacons = np.array([[0.1, 0.1], [0.9, 0.15], [0.85, 0.9], [0.15, 0.85], [0.5, 1.0]])
    pose = np.array([0.45, 0.5, 0.3])
    clean = bearings_to(pose, beacons)
    errors = {m: [] for m in METHODS}
    for _ in range(2000):
        noisy = clean + rng.normal(0, 1e-3, 5)
        for m in METHODS:
            errors[m].append(localize(beacons, noisy, 0.0, 1e-6, m).pose[:2] - pose[:2])
    lsq = np.array(errors["lsq"])
    predicted = localize(beacons, clean, 0.0, 1e-6, "lsq").covariance
    np.testing.assert_allclose(np.diag(np.cov(lsq.T)), np.diag(predicted)[:2], rtol=0.1)
    mse = {m: np.mean(np.sum(np.square(errors[m]), axis=1)) for m in METHODS}
    assert mse["lsq"] < mse["best"]
    assert mse["fused"] < mse["best"]


def test_bad_input():
    with pytest.raises(ValueError, match="at least 3"):
        localize(np.zeros((2, 2)), np.zeros(2), 0.0, 0.0)
    with pytest.raises(ValueError, match="method"):
        localize(np.eye(3)[:, :2], np.zeros(3), 0.0, 0.0, "magic")
