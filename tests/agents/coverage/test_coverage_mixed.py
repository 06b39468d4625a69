"""Static range model (Eq. 50), coverage threshold (Eqs. 51-52), mixed coverage, radio energy
(Appendix A) and the iterative model update (Fig. 37)."""

import numpy as np
import pytest

from beaconswarm.agents.coverage.communication import (
    combined_objective,
    communication_cost,
    data_rates,
    delivery_costs,
    relay_energy,
    transmit_energy,
)
from beaconswarm.agents.coverage.density import drifting_density, thesis_density
from beaconswarm.agents.coverage.mixed import informative_region, peak_sites, place_static_sensors, region_coverage, residual_density
from beaconswarm.agents.coverage.objective import coverage_objective
from beaconswarm.agents.coverage.params import DEFAULT, RadioEnergyParams, RangeSensorParams
from beaconswarm.agents.coverage.sensing import joint_range_coverage, range_coverage, sensor_mass
from beaconswarm.agents.coverage.space import MissionSpace, grid

SQUARE = MissionSpace.unit_square()
RANGE = RangeSensorParams(r=0.1, r_l=0.05, lam=0.5, beta=0.5)


def test_range_model_piecewise_values():
    s = np.array([0.5, 0.5])
    d = np.array([0.0, 0.05, 0.09, 0.1499, 0.15, 0.3])
    pts = np.column_stack([0.5 + d, np.full_like(d, 0.5)])
    expected = [1.0, 1.0, np.exp(-0.5 * 0.04**0.5), np.exp(-0.5 * 0.0999**0.5), 0.0, 0.0]
    np.testing.assert_allclose(range_coverage(pts, s, RANGE), expected, rtol=1e-6)
    two = joint_range_coverage(pts[2:3], np.array([s, s]), RANGE)[0]
    assert two == pytest.approx(1 - (1 - expected[2]) ** 2)


def test_bad_range_parameters_raise():
    with pytest.raises(ValueError, match="r_l"):
        RangeSensorParams(r=0.1, r_l=0.2)


@pytest.fixture(scope="module")
def model():
    g = grid(SQUARE, 0.01)
    return g, np.where(g.free, thesis_density(g.centres), 0.0)


def test_static_sensors_sit_on_the_peaks_and_meet_the_threshold(model):
    g, values = model
    peaks = peak_sites(values, g, DEFAULT.r_min, 0.15)
    assert len(peaks) == 3
    np.testing.assert_allclose(peaks[0], [0.8, 0.8], atol=0.011)  # the global maximum first
    sites, achieved = place_static_sensors(values, g, DEFAULT.r_min, 0.9, RANGE)
    region = informative_region(values, g, DEFAULT.r_min)
    assert achieved >= 0.9 and region_coverage(region, g, sites, RANGE) == achieved
    fewer, short = place_static_sensors(values, g, DEFAULT.r_min, 0.9, RANGE, max_sensors=3)
    assert len(fewer) == 3 and short < 0.9
    residual = residual_density(values, g, sites, RANGE)
    assert np.all(residual <= values + 1e-15) and residual[region].max() <= 0.1 * values[region].max()
    with pytest.raises(ValueError, match="C_th"):
        place_static_sensors(values, g, DEFAULT.r_min, 1.5, RANGE)


def test_radio_energy_and_relaying():
    e = RadioEnergyParams(gamma=180e-9, beta=10e-12, n=2, eta=50e-9)
    assert transmit_energy(10.0, e) == pytest.approx(180e-9 + 10e-12 * 100)
    assert relay_energy(10.0, e) == pytest.approx(180e-9 + 50e-9 + 1e-9)
    sensors = np.array([[150.0, 0.0], [300.0, 0.0]])
    direct = transmit_energy(np.array([150.0, 300.0]), e) + e.eta
    costs = delivery_costs(sensors, np.zeros(2), e)
    assert costs[0] == pytest.approx(direct[0])
    # two 150 m hops (2 * (230 + 225) nJ) beat one 300 m hop (230 + 900 nJ)
    assert costs[1] == pytest.approx(2 * (230e-9 + 225e-9)) and costs[1] < direct[1]
    assert np.isinf(delivery_costs(sensors, np.zeros(2), e, radio_range=50.0)).all()


def test_rates_and_combined_objective(model):
    g, _ = model
    ones = np.where(g.free, 1.0, 0.0)
    s = np.array([[0.3, 0.3], [0.7, 0.7]])
    rates = data_rates(s, ones, g, DEFAULT.sensing, bits_per_detection=10.0)
    np.testing.assert_allclose(rates, 10.0 * sensor_mass(DEFAULT.sensing), rtol=0.01)
    G = communication_cost(rates, delivery_costs(s, np.zeros(2), DEFAULT.energy))
    F = coverage_objective(s, ones, g, DEFAULT.sensing)
    assert combined_objective(F, G, 2.0, 3.0) == pytest.approx(2 * F - 3 * G)
    far = data_rates(s + 0.0, ones, g, DEFAULT.sensing) @ delivery_costs(s * 1.3, np.zeros(2), DEFAULT.energy)
    assert far > communication_cost(rates / 10.0, delivery_costs(s, np.zeros(2), DEFAULT.energy))


def test_iterative_update_beats_a_stale_model():
    from beaconswarm.agents.coverage.iterative import iterative_update
    from beaconswarm.agents.coverage.robot import CoverageContext
    from beaconswarm.agents.coverage.voronoi import tessellate

    g = grid(SQUARE, 0.02)
    tess = tessellate(g, 9, np.random.default_rng(0), 50)
    context = CoverageContext(SQUARE, g, tess, DEFAULT, "F3")
    report = iterative_update(context, drifting_density((0.0, -0.002)), [(0.1, 0.1)], phases=2, explore_iterations=150)
    assert report[0]["F_stale"] is None
    assert report[1]["F_updated"] > report[1]["F_stale"]
    assert all(r["known_fraction"] > 0.8 for r in report)


def test_combined_objective_gradient_matches_finite_differences():
    """J = w1 F - w2 G as an objective a robot can climb (direct links to the base)."""
    from beaconswarm.agents.coverage.communication import combined_gradient
    from beaconswarm.agents.coverage.params import SensingParams

    sensing = SensingParams(lam=2.0, radial_nodes=24, angular_nodes=128)
    energy = RadioEnergyParams(gamma=1e-3, beta=0.5, n=2, eta=1e-3)  # exaggerated so G matters
    g = grid(SQUARE, 0.001)
    values = np.where(g.free, thesis_density(g.centres), 0.0)
    base = np.array([0.0, 0.0])
    s = np.array([[0.35, 0.45], [0.5, 0.6]])

    def J(sensors):
        direct = transmit_energy(np.linalg.norm(sensors - base, axis=1), energy) + energy.eta
        G = communication_cost(data_rates(sensors, values, g, sensing), direct)
        return combined_objective(coverage_objective(sensors, values, g, sensing), G, 1.0, 2.0)

    h = 0.005
    for i in range(2):
        analytic = combined_gradient(s[i], np.delete(s, i, axis=0), base, thesis_density, SQUARE, sensing, energy, w1=1.0, w2=2.0)
        numeric = np.zeros(2)
        for a in range(2):
            up, down = s.copy(), s.copy()
            up[i, a] += h
            down[i, a] -= h
            numeric[a] = (J(up) - J(down)) / (2 * h)
        np.testing.assert_allclose(analytic, numeric, atol=0.03 * np.max(np.abs(numeric)))
