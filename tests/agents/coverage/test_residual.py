"""The distributed controller on the residual density R-hat (1 - C_static) (§5.5.2, Eqs. 33/37
with the static sensors of Eqs. 50-52): monotone ascent, against greedy placement, the no-sensor
limit, finite differences, bad input."""

import numpy as np
import pytest

from beaconswarm.agents.coverage import params as P
from beaconswarm.agents.coverage.density import thesis_density
from beaconswarm.agents.coverage.iterative import greedy_placement
from beaconswarm.agents.coverage.mixed import place_static_sensors, residual_density
from beaconswarm.agents.coverage.objective import gradient_step, local_coverage
from beaconswarm.agents.coverage.params import RangeSensorParams, SensingParams
from beaconswarm.agents.coverage.residual import (
    ascent_step,
    compare_with_greedy,
    deployment_starts,
    gradient_resolution,
    residual_controller,
    residual_function,
    residual_gradient,
)
from beaconswarm.agents.coverage.space import MissionSpace, grid

SQUARE = MissionSpace.unit_square()
PARAMS = P.DEFAULT


@pytest.fixture(scope="module")
def mixed():
    """The experiment's mixed setting: R-hat = R on the 0.01 m grid (the F3 map knows all of
    Omega, so its R-hat is R at the cells), 17 static sites, the residual, three robots."""
    g = grid(SQUARE, PARAMS.grid_spacing)
    model = np.where(g.free, thesis_density(g.centres), 0.0)
    sites, _ = place_static_sensors(model, g, PARAMS.r_min, PARAMS.coverage_threshold, PARAMS.range_sensor)
    residual = residual_density(model, g, sites, PARAMS.range_sensor)
    starts = deployment_starts(sites, P.MIXED_ROBOTS)
    run = residual_controller(starts, residual, g, SQUARE, PARAMS.sensing, PARAMS.motion)
    greedy = greedy_placement(residual, g, P.MIXED_ROBOTS, PARAMS.sensing)
    return g, model, sites, residual, run, greedy


def test_F_on_the_residual_rises_and_the_gradient_vanishes(mixed):
    g, _, _, residual, run, _ = mixed
    assert run.converged and run.stopped.all() and 0 < run.iterations < 500
    assert run.positions.shape == (run.iterations + 1, 3, 2) and run.F.shape == (run.iterations + 1,)
    # F on the grid changes in steps of whole cells entering or leaving a disk, so "non-decreasing"
    # is up to one cell's mass at the residual's maximum, max(R_res) h^2 (1.2e-4; worst measured
    # decrease 7.3e-5, on a 2 mm grid the decreases shrink to 5e-6: grid resolution, not ascent).
    cell = residual.max() * g.cell_area
    assert np.diff(run.F).min() >= -cell
    assert run.F[-1] >= run.F.max() - cell and run.F[-1] > 5 * run.F[0]  # measured 0.0149 -> 0.0917
    # the final |dF/ds_i| is below one rim node's term (the discretized gradient's resolution,
    # 0.032; measured max 0.0065) and a tenth of the largest starting one (0.17)
    final = np.linalg.norm(run.gradients[-1], axis=1)
    assert final.max() <= 0.5 * gradient_resolution(residual, PARAMS.sensing)
    assert final.max() <= 0.1 * np.linalg.norm(run.gradients[0], axis=1).max()


def test_controller_matches_greedy_placement(mixed):
    """Measured: from the peak sites the controller reaches 0.9971 of greedy's F (a different
    local maximum); started on greedy's placement it improves it by 0.42 %."""
    g, _, _, residual, run, greedy = mixed
    result = compare_with_greedy(run, residual, g, PARAMS.sensing, greedy=greedy)
    assert result["F_greedy"] == pytest.approx(0.0920, abs=5e-4)
    assert result["ratio"] >= 0.99
    assert compare_with_greedy(run, residual, g, PARAMS.sensing)["F_greedy"] == result["F_greedy"]
    refined = residual_controller(greedy, residual, g, SQUARE, PARAMS.sensing, PARAMS.motion)
    assert refined.F[0] == result["F_greedy"]
    assert refined.F[-1] >= 1.002 * result["F_greedy"]


def test_without_static_sensors_it_is_plain_gradient_ascent_on_rhat(mixed):
    g, model, sites, _, _, _ = mixed
    residual = residual_density(model, g, np.zeros((0, 2)), PARAMS.range_sensor)
    np.testing.assert_array_equal(residual, model)
    starts = np.array([(0.15, 0.35), (0.35, 0.10), (0.55, 0.95)])
    run = residual_controller(starts, residual, g, SQUARE, PARAMS.sensing, PARAMS.motion, iterations=60)

    # Eq. 37 ascent on the interpolated R-hat with the same step rule, written out
    rhat = lambda x: g.interpolate(model, x)  # noqa: E731
    p, gains, previous = starts.copy(), np.full(3, PARAMS.motion.gain), np.zeros((3, 2))
    gradient, reference = gradient_step(p, rhat, SQUARE, PARAMS.sensing), [starts]
    for _ in range(60):
        new, gains, held = ascent_step(p, gradient, previous, gains, SQUARE, PARAMS.motion)
        if held.all():
            break
        previous, p = gradient, new
        gradient = gradient_step(p, rhat, SQUARE, PARAMS.sensing)
        reference.append(p)
    reference = np.array(reference)
    assert run.positions.shape == reference.shape
    np.testing.assert_allclose(run.positions, reference, rtol=0, atol=1e-12)
    # a real run: the robots moved, and two of them came within 2D (the neighbour product acted)
    assert np.linalg.norm(run.positions[-1] - starts, axis=1).min() > 0.1
    d = np.linalg.norm(run.positions[:, :, None] - run.positions[:, None, :], axis=3)
    assert (d[:, ~np.eye(3, dtype=bool)] < 2 * PARAMS.sensing.radius).any()
    # and the static sensors do change the path
    with_sites = residual_controller(starts, residual_density(model, g, sites, PARAMS.range_sensor), g, SQUARE,
                                     PARAMS.sensing, PARAMS.motion, iterations=60)
    assert np.abs(with_sites.positions[-1] - run.positions[-1]).max() > 0.01


# A smooth member of Eq. 50's family (beta = 2, r - r_l -> 0: C = exp(-1000 d^2), whose step at
# r + r_l = 0.2 is e^{-40}), so that the disk quadratures converge spectrally and a 1e-5 check
# tests the calculus (R_res into Eq. 37), not quadrature error. Each static site sits near a
# robot's rim, where it changes the gradient by 15-34 %. The two robots are more than 2D apart:
# a neighbour's truncated p_k (Eq. 36) has a step inside the disk that no quadrature resolves
# to 1e-5 (the neighbour product is checked against finite differences in test_coverage_objective).
SMOOTH_STATIC = RangeSensorParams(r=0.1, r_l=0.1 - 1e-9, lam=1000.0, beta=2.0)
FD_SITES = np.array([[0.45, 0.62], [0.85, 0.33]])
FD_ROBOTS = np.array([[0.3, 0.5], [0.75, 0.5]])


@pytest.mark.parametrize("lam", [1e-4, 3.0])  # the thesis's lambda (rim term only) and one where the interior term counts
def test_the_followed_gradient_is_the_gradient_of_F_on_the_residual(lam):
    sensing = SensingParams(lam=lam)  # the robots' quadrature (12 x 48)
    residual = residual_function(thesis_density, FD_SITES, SMOOTH_STATIC)
    coarse = grid(SQUARE, 0.05)
    run = residual_controller(FD_ROBOTS, residual(coarse.centres), coarse, SQUARE, sensing, iterations=1, density=residual)
    followed = run.gradients[0]
    np.testing.assert_array_equal(followed, residual_gradient(FD_ROBOTS, residual, SQUARE, sensing))
    step = run.positions[1] - run.positions[0]  # the first move is along it
    np.testing.assert_allclose(step / np.linalg.norm(step, axis=1, keepdims=True),
                               followed / np.linalg.norm(followed, axis=1, keepdims=True), atol=1e-12)

    # F = sum_i int R_res p_i prod_{k < i} (1 - p_k) (Eq. 33 by inclusion), on a fine disk quadrature
    fine = SensingParams(lam=lam, radial_nodes=64, angular_nodes=1024)

    def F(s: np.ndarray) -> float:
        return sum(local_coverage(s[i], s[:i], residual, SQUARE, fine) for i in range(len(s)))

    h = 1e-4  # central differences: O(h^2) ~ 1e-7 relative here
    numeric = np.zeros_like(FD_ROBOTS)
    for i in range(len(FD_ROBOTS)):
        for a in range(2):
            up, down = FD_ROBOTS.copy(), FD_ROBOTS.copy()
            up[i, a] += h
            down[i, a] -= h
            numeric[i, a] = (F(up) - F(down)) / (2 * h)
    for i in range(len(FD_ROBOTS)):
        assert np.linalg.norm(followed[i] - numeric[i]) <= 1e-5 * np.linalg.norm(numeric[i]), i
    # the static sites matter: the gradient on R-hat alone differs by more than 10 %
    rhat_only = gradient_step(FD_ROBOTS, thesis_density, SQUARE, sensing)
    assert (np.linalg.norm(rhat_only - followed, axis=1) > 0.1 * np.linalg.norm(followed, axis=1)).all()


def test_pointwise_residual_equals_the_grid_residual(mixed):
    g, model, sites, residual, _, _ = mixed
    pointwise = residual_function(thesis_density, sites, PARAMS.range_sensor)(g.centres)
    np.testing.assert_allclose(pointwise, residual, rtol=1e-12, atol=1e-15)


def test_bad_input_raises(mixed):
    g, _, sites, residual, _, _ = mixed
    ok = np.array([[0.3, 0.3]])
    call = lambda **kw: residual_controller(**{"starts": ok, "residual_values": residual, "grid": g, "space": SQUARE,  # noqa: E731
                                               "sensing": PARAMS.sensing, **kw})
    with pytest.raises(ValueError, match="starts"):
        call(starts=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="starts"):
        call(starts=np.array([[1.5, 0.5]]))
    with pytest.raises(ValueError, match="starts"):
        call(starts=np.array([[np.nan, 0.5]]))
    with pytest.raises(ValueError, match="residual_values"):
        call(residual_values=residual[:-1])
    with pytest.raises(ValueError, match="residual_values"):
        call(residual_values=-residual)
    with pytest.raises(ValueError, match="iterations"):
        call(iterations=-1)
    with pytest.raises(ValueError, match="shrink"):
        call(shrink=1.0)
    with pytest.raises(ValueError, match="sites"):
        deployment_starts(sites[:2], 3)
    with pytest.raises(ValueError, match="count"):
        deployment_starts(sites, 0)
    with pytest.raises(ValueError, match="sensors"):
        residual_function(thesis_density, np.array([[np.inf, 0.0]]), PARAMS.range_sensor)
    with pytest.raises(ValueError, match="residual_values"):
        compare_with_greedy(call(iterations=0), residual[:10], g, PARAMS.sensing)
