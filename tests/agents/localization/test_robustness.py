"""localize() survives its own numerics: no exceptions on numbers, never confidently wrong."""

import numpy as np
import pytest
from scipy.stats import chi2

from beaconswarm.agents.localization import METHODS, bearings_to, localize
from beaconswarm.agents.localization import fusion
from beaconswarm.agents.localization.params import BEARING_VAR

#: 2-D 99.99 % chi-square quantile: "outside its own ellipse".
Q2 = chi2.ppf(0.9999, 2)


def test_chi2_table_matches_scipy():
    for k in range(1, 41):
        assert fusion.chi2_9999(k) == pytest.approx(chi2.ppf(0.9999, k), rel=5e-3 if k > 30 else 1e-5)


def _confidently_wrong(est, pose) -> bool:
    d = est.pose[:2] - pose[:2]
    m2 = d @ np.linalg.solve(est.covariance[:2, :2], d)
    return bool(np.hypot(*d) > 0.3 and not m2 <= Q2)


def test_lsq_never_raises_and_is_never_confidently_wrong_in_3000_random_trials():
    """5 random beacons in the unit square, random poses, the thesis's bearing noise.

    Before the damped solve and its validity checks, in these 3000 trials: 3 LinAlgError and 52
    confidently wrong estimates (> 0.3 m off, truth outside the 99.99 % ellipse, valid); after:
    none, 480 invalid.
    """
    rng = np.random.default_rng(2024)
    trials, invalid, wrong, outside = 3000, 0, 0, 0
    for _ in range(trials):
        beacons = rng.uniform(0.0, 1.0, (5, 2))
        pose = np.array([*rng.uniform(0.0, 1.0, 2), rng.uniform(-np.pi, np.pi)])
        bearings = bearings_to(pose, beacons) + rng.normal(0.0, np.sqrt(BEARING_VAR), 5)
        est = localize(beacons, bearings, 0.0, BEARING_VAR, "lsq")  # must not raise
        if not est.valid:
            invalid += 1
            assert np.all(np.isnan(est.pose))
            continue
        assert np.all(np.isfinite(est.pose)) and np.all(np.isfinite(est.covariance))
        wrong += _confidently_wrong(est, pose)
        d = est.pose[:2] - pose[:2]
        outside += not d @ np.linalg.solve(est.covariance[:2, :2], d) <= Q2
    assert wrong == 0
    # Not by giving up: most fixes stay valid (measured 480 / 3000 invalid here, 455 with seed 1),
    # and the valid ones are nearly consistent (measured 0.1-0.2 % outside the 99.99 % ellipse).
    assert invalid < 0.2 * trials
    assert outside <= 0.005 * (trials - invalid)


@pytest.mark.parametrize("cone, near, far, min_valid", [(0.05, 4.0, 6.0, 0), (0.3, 2.0, 3.0, 100)])
def test_lsq_narrow_field_of_view_is_valid_and_consistent_or_invalid(cone, near, far, min_valid):
    """Beacons far away in a narrow cone (an L-shaped hall's far wall): range is weakly determined.

    +-0.05 rad at 4-6 m: no fix can be trusted (all invalid, measured 0 / 300 valid; "best" and
    "fused" still answer, with their own covariances); +-0.3 rad at 2-3 m: measured 130 / 300 valid.
    """
    rng = np.random.default_rng(7)
    wrong = valid = 0
    for _ in range(300):
        angles = rng.uniform(-cone, cone, 5)
        dist = rng.uniform(near, far, 5)
        beacons = np.stack([dist * np.cos(angles), dist * np.sin(angles)], axis=1)
        pose = np.array([*rng.normal(0.0, 0.1, 2), rng.uniform(-np.pi, np.pi)])
        bearings = bearings_to(pose, beacons) + rng.normal(0.0, np.sqrt(BEARING_VAR), 5)
        for method in METHODS:
            est = localize(beacons, bearings, 0.0, BEARING_VAR, method)
            if method == "lsq" and est.valid:
                valid += 1
                wrong += _confidently_wrong(est, pose)
    assert wrong == 0
    assert valid >= min_valid


_SQUARE = np.array([[0.1, 0.1], [0.9, 0.2], [0.8, 0.9], [0.2, 0.8], [0.5, 0.5]])


def _degenerate_cases():
    line = np.array([[0.0, 0.0], [0.4, 0.0], [1.0, 0.0], [1.5, 0.0]])
    yield "collinear beacons, robot on their line", line, bearings_to(np.array([2.0, 0.0, 0.3]), line)
    dup = np.array([[0.2, 0.2], [0.2, 0.2], [0.8, 0.3]])
    yield "duplicate beacons (two distinct)", dup, bearings_to(np.array([0.5, 0.7, 0.1]), dup)
    dup4 = np.array([[0.2, 0.2], [0.2, 0.2], [0.8, 0.3], [0.8, 0.3]])
    yield "duplicate pairs (two distinct)", dup4, bearings_to(np.array([0.5, 0.7, 0.1]), dup4)
    same = np.full((4, 2), 0.3)
    yield "all beacons at one point", same, bearings_to(np.array([0.5, 0.7, 0.1]), same)
    for k in (0, 4):
        yield f"robot on beacon {k}", _SQUARE, bearings_to(np.array([*_SQUARE[k], 0.3]), _SQUARE)
    a = bearings_to(np.array([0.4, 0.6, 0.2]), _SQUARE)
    a[2] = np.nan
    yield "NaN bearing", _SQUARE, a
    yield "all bearings NaN", _SQUARE, np.full(5, np.nan)
    b = _SQUARE.copy()
    b[1, 0] = np.inf
    yield "infinite beacon", b, bearings_to(np.array([0.4, 0.6, 0.2]), _SQUARE)


@pytest.mark.parametrize("case", list(_degenerate_cases()), ids=lambda c: c[0])
def test_degenerate_inputs_give_an_invalid_lsq_estimate_and_never_raise(case):
    _, beacons, bearings = case
    for noise in (0.0, 1e-3):
        noisy = bearings + np.random.default_rng(0).normal(0.0, noise, bearings.shape)
        for method in METHODS:
            est = localize(beacons, noisy, 0.0, BEARING_VAR, method)
            assert est.pose.shape == (3,) and est.covariance.shape == (3, 3)
            if est.valid:
                assert np.all(np.isfinite(est.pose)) and np.all(np.isfinite(est.covariance))
        assert not localize(beacons, noisy, 0.0, BEARING_VAR, "lsq").valid


@pytest.mark.parametrize("method", METHODS)
def test_nan_inputs_are_invalid_for_every_method(method):
    a = bearings_to(np.array([0.4, 0.6, 0.2]), _SQUARE)
    a[0] = np.nan
    assert not localize(_SQUARE, a, 0.0, BEARING_VAR, method).valid
    assert not localize(_SQUARE, a * 0 + 0.1, np.nan, BEARING_VAR, method).valid


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("failing", ["solve", "eigh", "pinv"])
def test_a_linear_algebra_failure_is_an_invalid_estimate(monkeypatch, method, failing):
    def fail(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")

    a = bearings_to(np.array([0.4, 0.6, 0.2]), _SQUARE)
    expected_valid = localize(_SQUARE, a, 0.0, BEARING_VAR, method).valid
    assert expected_valid
    monkeypatch.setattr(np.linalg, failing, fail)
    est = localize(_SQUARE, a, 0.0, BEARING_VAR, method)
    uses = {"best": set(), "fused": {"solve", "pinv"}, "lsq": {"solve", "eigh"}}[method]
    assert est.valid == (failing not in uses)


def test_misuse_still_raises():
    with pytest.raises(ValueError, match="variances"):
        localize(_SQUARE, np.zeros(5), -1.0, BEARING_VAR)
    with pytest.raises(ValueError, match="bearings"):
        localize(_SQUARE, np.zeros(4), 0.0, BEARING_VAR)
