"""Integrity of a bearing fix (agents.localization.integrity): Monte Carlo false-alarm rate of
the consistency test on fault-free bearings, detection of a displaced beacon, and its exclusion
when five or more beacons are in view."""

from __future__ import annotations

import numpy as np
import pytest

from beaconswarm.agents.localization import bearings_to, localize
from beaconswarm.agents.localization.integrity import ALPHA, checked_fix, residuals

BEARING_VAR = 1e-3
BEACON_VAR = 1e-4
TRIALS = 400


def trial(rng: np.random.Generator, n: int, displaced: float = 0.0):
    """Beacons (n, 2) on a circle of radius 0.5 around (0.5, 0.5) with jitter, a robot near the
    centre, noisy bearings to the TRUE beacons; beacon 0's believed position is ``displaced`` m
    off its true one (the robot is told the belief)."""
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.3, 0.3, n)
    true = 0.5 + 0.5 * np.column_stack([np.cos(angles), np.sin(angles)])
    pose = np.array([0.5 + rng.uniform(-0.1, 0.1), 0.5 + rng.uniform(-0.1, 0.1), rng.uniform(-np.pi, np.pi)])
    belief = true + rng.normal(0, np.sqrt(BEACON_VAR), true.shape)
    direction = rng.uniform(0, 2 * np.pi)
    belief[0] += displaced * np.array([np.cos(direction), np.sin(direction)])
    bearings = bearings_to(pose, true) + rng.normal(0, np.sqrt(BEARING_VAR), n)
    return pose, belief, bearings


def test_residuals_of_a_perfect_fix_are_zero():
    pose = np.array([0.3, 0.4, 0.7])
    beacons = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.0, 0.0]])
    assert np.allclose(residuals(pose, beacons, bearings_to(pose, beacons), np.zeros(4), BEARING_VAR), 0.0)


@pytest.mark.parametrize("n", [4, 6])
def test_fault_free_fixes_rarely_raise_an_alarm(n):
    rng = np.random.default_rng(11)
    alarms = 0
    for _ in range(TRIALS):
        pose, belief, bearings = trial(rng, n)
        checked = checked_fix(belief, bearings, np.full(n, BEACON_VAR), BEARING_VAR)
        alarms += bool(checked.excluded) or not checked.estimate.valid
    # the test is linearized at the estimate: allow a few times the nominal rate, not more
    assert alarms <= max(3, 5 * ALPHA * TRIALS), alarms


@pytest.mark.parametrize("n, most_bad", [(4, 0.5), (6, 0.25)])
def test_a_displaced_beacon_rarely_gets_through(n, most_bad):
    """A beacon 0.2 m from where it says it is, in a random direction (along the line of sight a
    move changes no bearing: no test can see it, and it does little harm). Fixes more than 5 cm
    off: the raw fix against the checked one; with 6 beacons the culprit is the one excluded.
    Measured (seed 12): 4 beacons, 249 raw bad fixes of 400 -> 93 (201 refused); 6 beacons,
    196 -> 38, beacon 0 excluded 240 times, another 13 times."""
    rng = np.random.default_rng(12)
    bad_raw = bad_checked = wrong = 0
    for _ in range(TRIALS):
        pose, belief, bearings = trial(rng, n, displaced=0.2)
        raw = localize(belief, bearings, np.full(n, BEACON_VAR), BEARING_VAR)
        checked = checked_fix(belief, bearings, np.full(n, BEACON_VAR), BEARING_VAR)
        bad_raw += raw.valid and np.hypot(*(raw.pose[:2] - pose[:2])) > 0.05
        bad_checked += checked.estimate.valid and np.hypot(*(checked.estimate.pose[:2] - pose[:2])) > 0.05
        wrong += bool(checked.excluded) and 0 not in checked.excluded
    assert bad_raw > 0.4 * TRIALS  # the fault is a real one
    assert bad_checked <= most_bad * bad_raw, (bad_checked, bad_raw)
    assert wrong <= 0.05 * TRIALS


def test_three_beacons_cannot_be_checked():
    rng = np.random.default_rng(13)
    pose, belief, bearings = trial(rng, 3, displaced=0.3)
    checked = checked_fix(belief, bearings, np.full(3, BEACON_VAR), BEARING_VAR)
    assert checked.chi2 is None and checked.excluded == () and checked.estimate.valid


def _statistic_numpy(pose, beacons, bearings, beacon_var, bearing_var, iterations):
    """The statistic by numpy's least squares on the stacked Jacobian (the reference of the
    plain-float Gauss-Newton in ``integrity._statistic``)."""
    pose = np.array(pose, dtype=float)
    z = residuals(pose, beacons, bearings, beacon_var, bearing_var)
    best = float(z @ z)
    for _ in range(iterations):
        d = beacons - pose[:2]
        d2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
        sigma = np.sqrt(bearing_var + beacon_var / d2)
        jacobian = -np.column_stack([d[:, 1] / d2, -d[:, 0] / d2, -np.ones(len(d2))]) / sigma[:, None]
        trial = pose + np.linalg.lstsq(jacobian, -z, rcond=None)[0]
        z_trial = residuals(trial, beacons, bearings, beacon_var, bearing_var)
        if not float(z_trial @ z_trial) < best:
            break
        pose, z, best = trial, z_trial, float(z_trial @ z_trial)
    return best


def test_the_statistic_matches_numpys_least_squares():
    from beaconswarm.agents.localization import integrity

    rng = np.random.default_rng(11)
    compared = 0
    for trial in range(300):
        n = int(rng.integers(4, 9))
        beacons = rng.uniform(0.0, 1.0, (n, 2))
        truth = np.array([*rng.uniform(0.0, 1.0, 2), rng.uniform(-3.0, 3.0)])
        bearings = bearings_to(truth, beacons) + rng.normal(0.0, 0.03, n)
        if trial % 5 == 0:
            bearings[0] += 0.4  # an inconsistent bearing: a large statistic, several steps
        var = np.full(n, 1e-4)
        fix = localize(beacons, bearings, var, 0.001)
        if not fix.valid:
            continue
        fast = integrity._statistic(fix, beacons, bearings, var, 0.001, list(range(n)))
        reference = _statistic_numpy(fix.pose, beacons, bearings, var, 0.001, integrity.ITERATIONS)
        assert fast == pytest.approx(reference, rel=1e-9, abs=1e-12)
        compared += 1
    assert compared > 250


def test_a_rank_deficient_step_falls_back_to_the_minimum_norm_step():
    from beaconswarm.agents.localization import integrity

    # Every row of J equal (all beacons at one point): rank 1, no Cholesky; numpy's minimum-norm
    # least-squares step, and a finite statistic no larger than at the start.
    rows = [(0.5, -0.25, 1.0, 0.3)] * 4
    step = integrity._gauss_newton_step(rows)
    expected = np.linalg.lstsq(np.array([r[:3] for r in rows]), -np.array([r[3] for r in rows]), rcond=None)[0]
    assert step == pytest.approx(tuple(expected), rel=1e-12)
    assert integrity._gauss_newton_step([(float("nan"), 0.0, 1.0, 0.1)] * 3) is None
