"""F (Eq. 33) and its distributed gradient (Eq. 37 + rim term) against finite differences,
the Li-Cassandras closed form and Monte Carlo."""

import numpy as np
import pytest

from beaconswarm.agents.coverage.density import thesis_density
from beaconswarm.agents.coverage.objective import (
    coverage_objective,
    dense_gradient,
    gradient_step,
    local_coverage,
    local_gradient,
    neighbour_lists,
)
from beaconswarm.agents.coverage.params import SensingParams
from beaconswarm.agents.coverage.sensing import detection_probability, joint_detection, sensor_mass
from beaconswarm.agents.coverage.space import MissionSpace, grid

SQUARE = MissionSpace.unit_square()


@pytest.fixture(scope="module")
def fine():
    g = grid(SQUARE, 0.001)
    return g, np.where(g.free, thesis_density(g.centres), 0.0)


def _fd(sensors, values, g, params, h=0.005):
    out = np.zeros_like(sensors)
    for i in range(len(sensors)):
        for a in range(2):
            up, down = sensors.copy(), sensors.copy()
            up[i, a] += h
            down[i, a] -= h
            out[i, a] = (coverage_objective(up, values, g, params) - coverage_objective(down, values, g, params)) / (2 * h)
    return out


@pytest.mark.parametrize("lam", [1e-4, 3.0])
@pytest.mark.parametrize(
    "sensors",
    [[[0.3, 0.45]], [[0.3, 0.45], [0.5, 0.55]], [[0.1, 0.9]]],
    ids=["alone", "overlapping", "at-the-border"],
)
def test_gradient_matches_finite_differences(fine, lam, sensors):
    g, values = fine
    params = SensingParams(lam=lam, radial_nodes=24, angular_nodes=128)
    sensors = np.array(sensors)
    analytic = gradient_step(sensors, thesis_density, SQUARE, params)
    numeric = _fd(sensors, values, g, params)
    scale = np.max(np.abs(numeric))
    assert scale > 0.01  # a meaningful gradient, not two zeros agreeing
    np.testing.assert_allclose(analytic, numeric, atol=0.03 * scale)


def test_rim_term_dominates_with_the_thesis_lambda():
    """With lambda = 1e-4 the printed Eq. 37 (interior term only) is ~1e-4 of the true gradient."""
    params = SensingParams()
    s = np.array([0.3, 0.45])
    full = local_gradient(s, np.zeros((0, 2)), thesis_density, SQUARE, params)
    ring_only = local_gradient(s, np.zeros((0, 2)), thesis_density, SQUARE, SensingParams(lam=0.0))
    np.testing.assert_allclose(full, ring_only, rtol=1e-3)
    assert np.linalg.norm(full) > 0.1


@pytest.mark.parametrize("lam", [1e-4, 0.5, 5.0, 40.0])
def test_closed_form_sensor_mass_matches_quadrature(lam):
    params = SensingParams(lam=lam, radius=0.2)
    g = grid(SQUARE, 0.0005)
    idx = g.cells_within(np.array([0.5, 0.5]), params.radius)
    numeric = np.sum(detection_probability(g.centres[idx], np.array([0.5, 0.5]), params)) * g.cell_area
    assert sensor_mass(params) == pytest.approx(numeric, rel=2e-3)


def test_li_cassandras_no_overlap_gives_n_times_one_mass():
    params = SensingParams(lam=2.0, radius=0.1)
    g = grid(SQUARE, 0.0005)
    ones = np.where(g.free, 1.0, 0.0)
    sensors = np.array([[0.2, 0.2], [0.5, 0.2], [0.8, 0.2], [0.2, 0.6], [0.5, 0.65], [0.8, 0.8]])
    F = coverage_objective(sensors, ones, g, params)
    assert F == pytest.approx(len(sensors) * sensor_mass(params), rel=2e-3)
    # and overlap strictly loses mass
    crowded = sensors.copy()
    crowded[1] = [0.25, 0.22]
    assert coverage_objective(crowded, ones, g, params) < F * 0.95


def test_joint_detection_matches_monte_carlo():
    params = SensingParams(p0=0.8, lam=4.0, radius=0.3)
    sensors = np.array([[0.4, 0.5], [0.55, 0.5], [0.5, 0.7]])
    x = np.array([[0.5, 0.55], [0.3, 0.3], [0.9, 0.9]])
    rng = np.random.default_rng(1)
    p = np.stack([detection_probability(x, s, params) for s in sensors], axis=1)
    detected = (rng.random((200_000, *p.shape)) < p).any(axis=2).mean(axis=0)
    np.testing.assert_allclose(joint_detection(x, sensors, params), detected, atol=4e-3)
    assert joint_detection(x, sensors, params)[2] == 0.0  # out of every disk


def test_local_coverage_is_the_marginal_share_of_F(fine):
    g, values = fine
    params = SensingParams(lam=3.0, radial_nodes=24, angular_nodes=128)
    s = np.array([[0.4, 0.5], [0.55, 0.6]])
    share = local_coverage(s[0], s[1:], thesis_density, SQUARE, params)
    drop = coverage_objective(s, values, g, params) - coverage_objective(s[1:], values, g, params)
    assert share == pytest.approx(drop, rel=5e-3)


def test_local_gradient_ignores_robots_beyond_2d_and_equals_dense():
    params = SensingParams()
    rng = np.random.default_rng(3)
    positions = rng.uniform(0, 1, size=(12, 2))
    far = np.array([[5.0, 5.0]])
    a = local_gradient(positions[0], positions[1:], thesis_density, SQUARE, params)
    b = local_gradient(positions[0], np.vstack([positions[1:], far]), thesis_density, SQUARE, params)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(gradient_step(positions, thesis_density, SQUARE, params), dense_gradient(positions, thesis_density, SQUARE, params), atol=1e-12)


def test_neighbour_lists_match_brute_force():
    params = SensingParams(radius=0.1)
    p = np.random.default_rng(5).uniform(0, 1, size=(60, 2))
    lists = neighbour_lists(p, params)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    for i, b in enumerate(lists):
        expected = [j for j in range(len(p)) if j != i and d[i, j] < 0.2]
        assert b.tolist() == expected


@pytest.mark.parametrize(
    "kwargs, word",
    [({"p0": 1.5}, "p0"), ({"lam": -1.0}, "lam"), ({"radius": 0.0}, "radius"), ({"angular_nodes": 2}, "quadrature")],
)
def test_bad_sensing_parameters_raise(kwargs, word):
    with pytest.raises(ValueError, match=word):
        SensingParams(**kwargs)


def test_bad_positions_raise():
    params = SensingParams()
    with pytest.raises(ValueError, match="position"):
        local_gradient(np.array([np.nan, 0.5]), np.zeros((0, 2)), thesis_density, SQUARE, params)
    with pytest.raises(ValueError, match="sensors"):
        coverage_objective(np.array([[np.inf, 0.0]]), np.ones(100), grid(SQUARE, 0.1), params)
    with pytest.raises(ValueError, match="points"):
        detection_probability(np.zeros((3, 3)), np.zeros(2), params)


def test_gradient_with_an_obstacle_in_the_disk_matches_finite_differences():
    """Non-convex Omega: blocked cells hold no events, and the rim term skips them."""
    space = MissionSpace.polygon(SQUARE.boundary, obstacles=[((0.45, 0.3), (0.6, 0.3), (0.6, 0.6), (0.45, 0.6))])
    g = grid(space, 0.001)
    values = np.where(g.free, thesis_density(g.centres), 0.0)
    params = SensingParams(radial_nodes=24, angular_nodes=128)
    s = np.array([[0.35, 0.42]])
    analytic = gradient_step(s, thesis_density, space, params)
    numeric = _fd(s, values, g, params)
    free_space = gradient_step(s, thesis_density, SQUARE, params)
    assert np.linalg.norm(free_space - numeric) > 0.1 * np.linalg.norm(numeric)  # the obstacle matters
    np.testing.assert_allclose(analytic, numeric, atol=0.03 * np.max(np.abs(numeric)))


def test_local_terms_are_the_gradient_and_the_coverage_bit_for_bit():
    """The robot evaluates its disk once for both Eq. 37 and its share of F."""
    from beaconswarm.agents.coverage import MissionSpace, thesis_density
    from beaconswarm.agents.coverage.objective import local_coverage, local_gradient, local_terms
    from beaconswarm.agents.coverage.params import DEFAULT

    space = MissionSpace.polygon([[0, 0], [1, 0], [1, 1], [0, 1]], [[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]])
    rng = np.random.default_rng(4)
    for _ in range(40):
        p, near = rng.random(2), rng.random((int(rng.integers(0, 4)), 2))
        g, c = local_terms(p, near, thesis_density, space, DEFAULT.sensing)
        assert np.array_equal(g, local_gradient(p, near, thesis_density, space, DEFAULT.sensing))
        assert c == local_coverage(p, near, thesis_density, space, DEFAULT.sensing)
