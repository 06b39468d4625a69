"""total_covariance against finite differences and Monte Carlo; variance maps; bad input."""

import numpy as np
import pytest

from beaconswarm.agents.localization import bearings_to, total, total_covariance, total_jacobian, variance_map
from beaconswarm.agents.localization.params import beacons_table1

BEACONS = beacons_table1()
SPACING = np.linalg.norm(BEACONS[0] - BEACONS[1])


def _pose_vector(beacons_flat, bearings):
    result = total(beacons_flat.reshape(3, 2), bearings)
    return np.array([*result.position, result.heading])


@pytest.mark.parametrize("point", [(0.45, 0.4), (0.9, 0.1), (0.1, 0.95), (0.5, 0.5)])
def test_jacobian_matches_central_differences_of_total(point):
    pose = np.array([*point, 0.7])
    bearings = bearings_to(pose, BEACONS)
    jac = total_jacobian(BEACONS, bearings)
    inputs = np.concatenate([BEACONS.ravel(), bearings])
    h = 1e-6
    numeric = np.empty((3, 9))
    for k in range(9):
        e = np.zeros(9)
        e[k] = h
        numeric[:, k] = (_pose_vector((inputs + e)[:6], (inputs + e)[6:]) - _pose_vector((inputs - e)[:6], (inputs - e)[6:])) / (2 * h)
    np.testing.assert_allclose(jac, numeric, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    "beacon_var, bearing_var",
    [((2e-3 * SPACING) ** 2, 0.0), (0.0, 1e-6), ((2e-3 * SPACING) ** 2, 1e-6), (np.array([1e-6, 0.0, 4e-6]), np.array([1e-6, 0, 2e-6]))],
    ids=["beacons", "bearings", "both", "per-beacon"],
)
@pytest.mark.parametrize("point", [(0.45, 0.4), (0.15, 0.2), (0.8, 0.9)])
def test_covariance_matches_monte_carlo_in_the_linear_regime(beacon_var, bearing_var, point):
    rng = np.random.default_rng(abs(hash((point, str(beacon_var), str(bearing_var)))) % 2**32)
    pose = np.array([*point, 0.3])
    bearings = bearings_to(pose, BEACONS)
    predicted = total_covariance(BEACONS, bearings, beacon_var, bearing_var)
    assert np.sqrt(predicted[0, 0] + predicted[1, 1]) <= 0.01 * SPACING  # linear regime
    n = 200_000
    bvar = np.broadcast_to(beacon_var, (3,))
    avar = np.broadcast_to(bearing_var, (3,))
    noisy_beacons = BEACONS + rng.normal(size=(n, 3, 2)) * np.sqrt(bvar)[:, None]
    noisy_bearings = bearings + rng.normal(size=(n, 3)) * np.sqrt(avar)
    result = total(noisy_beacons, noisy_bearings)
    samples = np.concatenate([result.position, result.heading[:, None]], axis=1)
    samples[:, 2] = pose[2] + np.angle(np.exp(1j * (samples[:, 2] - pose[2])))
    empirical = np.cov(samples.T)
    # 200k samples: the variance estimate's relative standard error is sqrt(2/n) ~ 0.3 %.
    np.testing.assert_allclose(np.diag(empirical), np.diag(predicted), rtol=0.05)


def test_full_beacon_covariance_equals_isotropic_when_isotropic():
    bearings = bearings_to(np.array([0.3, 0.6, 0.0]), BEACONS)
    iso = total_covariance(BEACONS, bearings, np.array([1e-4, 2e-4, 3e-4]), 1e-3)
    full = total_covariance(BEACONS, bearings, np.array([1e-4, 2e-4, 3e-4])[:, None, None] * np.eye(2), 1e-3)
    np.testing.assert_allclose(full, iso, rtol=1e-12)


def test_variance_map_matches_pointwise_covariance_and_is_infinite_on_the_circle():
    xs = np.linspace(0.0, 1.0, 101)
    ys = np.linspace(0.0, 1.0, 91)
    vm = variance_map(BEACONS, xs, ys, 0.01, 0.001)
    assert vm.mean.shape == (91, 101)
    rng = np.random.default_rng(0)
    for _ in range(20):
        i, j = rng.integers(0, 91), rng.integers(0, 101)
        cov = total_covariance(BEACONS, bearings_to(np.array([xs[j], ys[i], 0.0]), BEACONS), 0.01, 0.001)
        assert vm.x[i, j] == pytest.approx(cov[0, 0], rel=1e-9)
        assert vm.y[i, j] == pytest.approx(cov[1, 1], rel=1e-9)
        assert vm.mean[i, j] == pytest.approx(0.5 * (cov[0, 0] + cov[1, 1]), rel=1e-9)
    # on the beacons' circle (centre (0.5, 0.5), radius 0.3) the variance blows up
    angle = 1.0
    on = variance_map(BEACONS, np.array([0.5 + 0.3 * np.cos(angle)]), np.array([0.5 + 0.3 * np.sin(angle)]), 0.01, 0.001)
    inside = variance_map(BEACONS, np.array([0.5]), np.array([0.5]), 0.01, 0.001)
    assert on.mean[0, 0] > 1e6 * inside.mean[0, 0]


def test_beacon_variance_of_one_beacon_only_raises_the_map():
    xs = ys = np.linspace(0.05, 0.95, 40)
    none = variance_map(BEACONS, xs, ys, 0.0, 0.001)
    one = variance_map(BEACONS, xs, ys, np.array([0.01, 0.0, 0.0]), 0.001)
    assert np.all(one.mean >= none.mean)


@pytest.mark.parametrize(
    "beacon_var, bearing_var, name",
    [(-1.0, 0.0, "beacon_var"), (0.0, -1.0, "bearing_var"), (np.zeros(4), 0.0, "beacon_var"), (0.0, np.zeros(2), "bearing_var"), (np.nan, 0.0, "beacon_var")],
)
def test_bad_variances_name_the_argument(beacon_var, bearing_var, name):
    bearings = bearings_to(np.array([0.3, 0.6, 0.0]), BEACONS)
    with pytest.raises(ValueError, match=name):
        total_covariance(BEACONS, bearings, beacon_var, bearing_var)


def test_variance_map_bad_grid():
    with pytest.raises(ValueError, match="xs"):
        variance_map(BEACONS, np.zeros((2, 2)), np.zeros(3), 0.01, 0.001)


def test_unscented_fast_path_is_the_general_one():
    """Isotropic beacon variances take ``unscented_rows``; the same variances as (3, 2, 2)
    matrices take the general sigma-point path: the covariances agree."""
    from beaconswarm.agents.localization import covariance

    total_covariance_unscented, unscented_rows = covariance.total_covariance_unscented, covariance.unscented_rows

    rng = np.random.default_rng(4)
    beacons = rng.uniform(0.0, 1.0, (200, 3, 2))
    bearings = rng.uniform(-np.pi, np.pi, (200, 3))
    var = rng.uniform(0.0, 1e-2, (200, 3))
    fast = total_covariance_unscented(beacons, bearings, var, 0.001)
    general = total_covariance_unscented(beacons, bearings, var[..., None, None] * np.eye(2), 0.001)
    assert np.array_equal(np.isnan(fast), np.isnan(general))
    ok = np.isfinite(general)
    assert ok.sum() > 100 * 9
    np.testing.assert_allclose(fast[ok], general[ok], rtol=1e-9, atol=1e-15)
    pose, valid, cov = unscented_rows(beacons.reshape(-1, 6), bearings, var, np.full((200, 3), 0.001))
    tri = total(beacons, bearings)
    assert np.array_equal(valid, tri.valid)
    np.testing.assert_array_equal(pose[valid, :2], tri.position[valid])
    np.testing.assert_array_equal(pose[valid, 2], tri.heading[valid])
    np.testing.assert_array_equal(np.nan_to_num(cov, nan=-1.0), np.nan_to_num(fast, nan=-1.0))
